"""`hev bench convergence`'s counting: episodes and seconds to a threshold, only at evaluations
where the run is charge-sustaining, against a hand-made history (no training here)."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from hevems_cli.bench.convergence import evaluations, first_reached, run_figures, summary_rows, table

SOC0 = 0.6


def _history():
    # (episode, wall_s, gap %, SoC_N); by hand: 5 % first at episode 24 (episode 16 is within 5 %
    # but ends 0.05 below SoC_0), 3 % first at episode 40 (SoC_N - SoC_0 = 0.02, the boundary;
    # episode 32's dead end, a NaN gap, never counts)
    rows = [(8, 10.0, 12.0, 0.600), (16, 20.0, 4.0, 0.550), (24, 30.0, 4.5, 0.610), (32, 40.0, math.nan, 0.600),
            (40, 50.0, 2.9, 0.620), (48, 60.0, 1.0, 0.630)]
    return [{"episode": e, "wall_s": w, "gap_pct": g, "soc_final": s} for e, w, g, s in rows]


def test_thresholds_count_only_charge_sustaining_evaluations():
    h = _history()
    assert first_reached(h, 5.0, SOC0)["episode"] == 24
    assert first_reached(h, 3.0, SOC0)["episode"] == 40
    assert first_reached(h, 0.5, SOC0) is None
    # just outside the tolerance at episode 40: 3 % waits for... nothing (episode 48 is 0.03 off)
    h[4]["soc_final"] = 0.6201
    assert first_reached(h, 3.0, SOC0) is None
    # without the filter (a wide tolerance) episode 16 would have counted
    assert first_reached(_history(), 5.0, SOC0, tol=0.1)["episode"] == 16


def test_run_figures_and_the_table_cells():
    fig = run_figures(_history(), SOC0, final_gap_pct=1.0, final_soc=0.63)
    assert (fig["episodes_to_5pct"], fig["wall_s_to_5pct"]) == (24, 30.0)
    assert (fig["episodes_to_3pct"], fig["wall_s_to_3pct"]) == (40, 50.0)
    assert fig["final_charge_sustaining"] is False and fig["evaluations"] == 6
    never = run_figures(_history()[:2], SOC0, final_gap_pct=4.0, final_soc=0.55)
    assert never["episodes_to_5pct"] is None and never["wall_s_to_3pct"] is None
    early = run_figures([{"episode": 8, "wall_s": 5.0, "gap_pct": 2.0, "soc_final": 0.6}], SOC0, 2.0, 0.6)
    runs = [{"agent": "a", "signal": "paper", **f} for f in (fig, never, early)]
    runs.append({"agent": "b", "signal": "paper", **never})
    rows = summary_rows(runs)
    assert [(r["agent"], r["runs"]) for r in rows] == [("a", 3), ("b", 1)]
    a = rows[0]
    # median [min, max] over the runs that reached: episodes 24 and 8 -> 16 [8, 24]
    assert a["episodes_to_5pct"] == "16 [8, 24]" and a["reached_5pct"] == 2
    assert a["episodes_to_3pct"] == "24 [8, 40]" and a["wall_s_to_3pct"] == "28 [5, 50]"
    assert a["final_gap_pct"] == "2.00 [1.00, 4.00]" and a["final_charge_sustaining"] == 1
    assert rows[1]["episodes_to_5pct"] == "-" and rows[1]["reached_3pct"] == 0
    text = table(rows)
    assert "| a | paper | 16 [8, 24] | 2/3 |" in text and "| b | paper | - | 0/1 |" in text


def test_evaluations_are_read_from_a_learning_curve():
    """Rows without an evaluation (NaN after the DataFrame round trip) are skipped; a dead end's
    NaN gap is kept (it has a final SoC) and never counts."""
    curve = pd.DataFrame([{"episode": 1, "wall_s": 1.0, "fuel_g": 1.0},
                          {"episode": 2, "wall_s": 2.0, "eval_gap_to_dp_pct": 4.0, "eval_soc_final": 0.6},
                          {"episode": 3, "wall_s": 3.0},
                          {"episode": 4, "wall_s": 4.0, "eval_gap_to_dp_pct": math.nan, "eval_soc_final": 0.59}])
    h = evaluations(curve.to_dict("records"))
    assert [e["episode"] for e in h] == [2, 4]
    assert first_reached(h, 5.0, SOC0)["wall_s"] == 2.0


def test_a_stopped_bench_keeps_its_finished_runs_in_the_journal(tmp_path):
    """The journal (one JSON line per finished run, in finishing order) gives the same table as
    the runs in the bench's order."""
    import json

    from hevems_cli.bench.convergence import table_from_journal

    fig = run_figures(_history(), SOC0, final_gap_pct=1.0, final_soc=0.63)
    runs = [{"agent": "ddpg", "signal": "paper", "seed": 0, **fig},
            {"agent": "ddpg_expert", "signal": "paper", "seed": 1, **fig},
            {"agent": "ddpg_expert", "signal": "paper", "seed": 0, **fig}]
    journal = tmp_path / "runs.jsonl"
    journal.write_text("".join(json.dumps(r) + "\n" for r in runs))
    text = table_from_journal(journal)
    assert text == table(summary_rows([runs[2], runs[1], runs[0]]))
    assert text.index("| ddpg_expert | paper |") < text.index("| ddpg | paper |")


def test_signals_are_chosen_by_name_in_the_benchs_order():
    from hevems_cli.bench.convergence import SIGNALS, chosen_signals
    from hevems_cli.errors import HevError

    assert chosen_signals(None) == list(SIGNALS)
    assert chosen_signals("default,paper") == ["paper", "default"]
    assert chosen_signals(" paper ") == ["paper"]
    for bad in ("papers", "paper,x", ","):
        with pytest.raises(HevError, match="--signals"):
            chosen_signals(bad)
