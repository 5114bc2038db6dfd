"""The probes of hevems_dev/probes/ (the evidence behind claims in docs/): each on a tiny input,
checked against something it does not compute itself (a hand count, a second implementation of the
same signal, physics). A refactor of the code a probe uses breaks its test here, not its evidence."""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from hevems_cli.configs import compose_typed
from hevems_cli.configs.common import ProblemConfig, VehicleConfig
from hevems_cli.cycles import Cycle
from hevems_cli.evaluation import baselines
from hevems_cli.model.api import prepare_steps, rollout
from hevems_cli.model.build import build_powertrain
from hevems_dev.probes import (
    _eval,
    eps_mixing,
    paper_variants,
    regen_fraction,
    signal_argmin,
    signal_shape,
    startup_ab,
    update_ab,
)
from tests.numba_warmup import SDP_COARSE

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def short_case():
    """What a `hev eval` method's factory sees, on the first 209 s hill of Japan 10-15."""
    pt = build_powertrain(VehicleConfig())
    c = Cycle.standard("japan_10_15")
    steps = prepare_steps(pt, Cycle("short", c.time_s[:210], c.speed_mps[:210]), "raise")
    return SimpleNamespace(cfg=SimpleNamespace(problem=ProblemConfig()), pt=pt, steps=steps)


def _engine_powers(case, factory) -> np.ndarray:
    p = case.cfg.problem
    return rollout(case.pt, case.steps, factory(case), p.soc_initial, p.soc_ref, p.delta)["p_engine_w"].to_numpy()


# ---- signal_argmin and signal_shape: two implementations of one price ---------------------------

def test_the_two_signal_probes_agree_on_the_agents_linear_price(short_case):
    """signal_argmin builds the price through `EcmsConfig` + `ecms_policy`; signal_shape evaluates
    the expression itself and calls the kernel: the same lambda(SoC) must give the same engine powers."""
    by_config = _engine_powers(short_case, signal_argmin.signal_policy(1.0, 2000.0, 0.0075))
    by_expr = _engine_powers(short_case, signal_shape.shaped_policy("362.9+2000*(ref+0.0075-soc)"))
    assert (by_config > 0).any() and (by_config == 0).any()  # the engine both runs and stops
    np.testing.assert_array_equal(by_config, by_expr)


def test_a_higher_price_of_charge_runs_the_engine_more(short_case):
    cheap = _engine_powers(short_case, signal_shape.shaped_policy("0.5*L0"))
    dear = _engine_powers(short_case, signal_shape.shaped_policy("2*L0"))
    assert dear.sum() > cheap.sum()


def test_variant_names_and_cycle_selection():
    assert signal_argmin.variant_name((1.0, 2000.0, 0.01)) == "s1_k2000_o0.01"
    assert signal_argmin.variant_name((1.0, 2000.0, 0.0, 0.5, 0.05, 8000.0)) == "s1_k2000_o0_kin0.5_hi0.05x8000"
    assert _eval.cycle_args("cycle2") == ["cycle=cycle2"]
    assert _eval.cycle_args("cmap_1_2") == ["cycle=catalog", "cycle.trip_id=cmap_1_2"]
    assert _eval.cycle_args("/x/short.csv") == ["cycle=file", "cycle.path=/x/short.csv", "cycle.name=short"]


@pytest.fixture
def registry_restored():
    """The probe registers its method into this process's registry, the very dict every module that
    imported `BASELINES` holds (so it is restored in place, not swapped for a copy)."""
    saved = dict(baselines.BASELINES)
    yield baselines.BASELINES
    baselines.BASELINES.clear()
    baselines.BASELINES.update(saved)


@pytest.mark.slow
def test_signal_argmin_runs_hev_eval_with_its_method(tmp_path, monkeypatch, registry_restored):
    from hevems_cli.bench.harness import short_cycle_csv

    monkeypatch.chdir(tmp_path)
    csv = short_cycle_csv(tmp_path)
    # the `sdp` method on two trips and a coarse grid (6 of its 12 CPU-s were the default SDP's
    # solve); DP keeps its default grid, as the assertion below compares against it
    signal_argmin.main(["1,2000,0.0075"], cycles=[str(csv)], out=tmp_path / "runs", overrides=SDP_COARSE)
    methods = json.loads((tmp_path / "runs" / "short" / "summary.json").read_text())["methods"]
    assert {"dp", "s1_k2000_o0.0075"} <= set(methods)
    r, dp = methods["s1_k2000_o0.0075"], methods["dp"]
    # DP minimises the Eq. 10 cost (not the SoC-corrected fuel of % of DP, which may pass 100)
    assert r["pct_of_dp"] > 0 and r["cost_total"] >= dp["cost_total"] - 1e-9


def test_signal_shape_score_counts_by_hand(tmp_path, capsys):
    def write(cycle, soc, cost, pct):
        d = tmp_path / cycle
        d.mkdir()
        methods = {"dp": {"soc_final": 0.6, "cost_total": 100.0, "pct_of_dp": 100.0},
                   "lin": {"soc_final": soc, "cost_total": cost, "pct_of_dp": pct}}
        (d / "summary.json").write_text(json.dumps({"methods": methods}))

    write("cmap_a_000001", 0.61, 104.0, 96.0)  # within, cheap
    write("cmap_b_000002", 0.57, 103.0, 97.0)  # drained: a miss
    write("cmap_c_000003", 0.60, 110.0, 91.0)  # dear: a miss
    write("cycle1", 0.60, 101.0, 99.0)
    write("cycle2", 0.60, 102.0, 98.0)
    signal_shape.score([], tmp_path, ["cmap_a_000001", "cmap_b_000002", "cmap_c_000003"])
    row = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| lin |")][0]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:6] == ["2", "2", "1", "1.040", "96.00"]  # within, cheap, both, median cost, median %
    assert cells[6] == "000002 0.570/1.030, 000003 0.600/1.100"
    assert cells[7:] == ["99.00 / 0.600 / 1.010", "98.00 / 0.600 / 1.020"]


# ---- regen_fraction ------------------------------------------------------------------------------

def test_braking_runs_are_the_maximal_runs():
    brake = [False, True, True, False, True, False, False, True]
    assert list(regen_fraction.braking_runs(brake)) == [(1, 2), (4, 4), (7, 7)]
    assert list(regen_fraction.braking_runs([])) == []


def test_a_stop_returns_part_of_its_kinetic_energy():
    """Physics: braking recovers some, never all, of the kinetic energy lost (losses, road load)."""
    pt = build_powertrain(VehicleConfig())
    gained, lost = regen_fraction.regen_fraction(pt, Cycle.standard("udds"))
    assert lost > 0 and 0.0 < gained / lost < 1.0


# ---- paper_variants and eps_mixing ---------------------------------------------------------------

def test_a_variant_spec_is_split_at_the_commas_between_keys():
    assert paper_variants.parse("td3=ddpg_expert:agent.twin_critics=true,agent.hidden=[256,256],agent.n_step=3") == (
        "td3", ("ddpg_expert", ["agent.twin_critics=true", "agent.hidden=[256,256]", "agent.n_step=3"]))
    assert paper_variants.parse("base=ddpg") == ("base", ("ddpg", []))


def test_the_eps_mixing_variants_are_keys_the_configs_have():
    """Each variant composes under the bench's job overrides and sets what its name says."""
    from hevems_cli.bench import convergence

    got = {}
    for name, (agent, extra) in eps_mixing.VARIANTS.items():
        cfg = compose_typed("train", [*convergence.job_overrides(agent, "paper", 0, 16, ["cycle=cycle1"]), *extra])
        got[name] = cfg.agent
    seed = got["ddpg_expert seed's eps 0.001^p"]
    assert got["ddpg_expert eps 0.1^p"].expert_eps_base == 0.1 != seed.expert_eps_base
    held = got["ddpg_expert eps 0.3 held"]
    assert held.expert_eps0 == 0.3 and held.expert_eps_decay is False and seed.expert_eps_decay is True


@pytest.mark.slow
def test_paper_variants_counts_one_tiny_run_per_variant(tmp_path, monkeypatch):
    from hevems_cli.bench.harness import short_cycle_csv

    monkeypatch.chdir(tmp_path)
    cycle = ["cycle=file", f"cycle.path={short_cycle_csv(tmp_path)}", "cycle.name=short"]
    variants = dict([paper_variants.parse("base=ddpg"), paper_variants.parse("n1=ddpg:agent.n_step=1")])
    text = paper_variants.run(variants, 1, 2, 1, tmp_path / "j.jsonl", cycle=cycle)
    rows = [ln for ln in text.splitlines() if ln.startswith("| ddpg |")]
    assert [r.split("|")[2].strip() for r in rows] == ["base", "n1"]
    runs = [json.loads(ln) for ln in (tmp_path / "j.jsonl").read_text().splitlines()]
    assert [r["signal"] for r in runs] == ["base", "n1"]
    # agent.n_step=1 is the default: the same seed gives the same run, so the variant's keys reach the run
    assert runs[0]["final_gap_pct"] == runs[1]["final_gap_pct"] and math.isfinite(runs[0]["final_gap_pct"])


# ---- the trees of the A/B probes ----------------------------------------------------------------

def test_a_trees_path_imports_its_own_stage_layer(tmp_path):
    import subprocess

    from hevems_dev.probes._turns import tree_pythonpath

    tree = tmp_path / "tree"
    for pkg in ("hevems_cli", "pipelines"):
        (tree / pkg).mkdir(parents=True)
        (tree / pkg / "__init__.py").write_text("")
    code = "import hevems_cli, hevems_pipelines; print(hevems_cli.__file__); print(hevems_pipelines.__file__)"

    def imported(pythonpath: str) -> list[str]:
        env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"PYTHONPATH": pythonpath}
        res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                             check=True)
        return [str(Path(p).resolve()) for p in res.stdout.split()]

    # the tree alone: its hevems_cli, but the editable install's stage layer (this checkout's)
    assert imported(str(tree))[1] == str(REPO / "pipelines" / "__init__.py")
    assert imported(tree_pythonpath(str(tree))) == [str(tree / "hevems_cli" / "__init__.py"),
                                                    str(tree / "pipelines" / "__init__.py")]
    assert sorted(p.name for p in tree.iterdir()) == ["hevems_cli", "pipelines"]  # nothing written in it


# ---- startup_ab ----------------------------------------------------------------------------------

@pytest.mark.slow
def test_startup_ab_times_each_tree(capsys):
    if not Path(startup_ab.HEV).exists():
        pytest.skip(f"no hev console script beside {sys.executable}")
    startup_ab.main(["1", f"here={REPO}", "--", "tracking.enabled=false"])
    out = capsys.readouterr().out
    assert "hev dp cycle=udds tracking.enabled=false: 1 repeats taking turns" in out
    (row,) = [ln.split() for ln in out.splitlines() if ln.strip().startswith("here")]
    wall, cpu = float(row[1]), float(row[4])
    assert 0 < cpu and 0 < wall < 120


# ---- update_ab -----------------------------------------------------------------------------------

@pytest.mark.slow
def test_update_ab_times_each_agent_and_compares_turn_by_turn(capsys):
    update_ab.main(["1", f"here={REPO}", f"again={REPO}", "--updates=5"])
    out = capsys.readouterr().out
    assert out.startswith("5 updates of each agent, 1 turn(s)")
    rows = {ln.split("|")[1].strip(): [c.strip() for c in ln.split("|")[2:-1]] for ln in out.splitlines()
            if ln.startswith("| ") and not ln.startswith("| agent")}
    assert set(rows) == set(update_ab.AGENTS)
    for here, again, ratio in rows.values():
        us = float(here.replace(",", ""))
        assert us > 0 and float(again.replace(",", "")) > 0
        lo, hi = (float(x) for x in ratio.split("[")[1].rstrip("]").split(","))
        assert lo == hi == float(ratio.split()[0])  # one turn: one ratio
