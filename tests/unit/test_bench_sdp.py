"""`hev bench sdp`'s pure parts: the per-repeat ratio and the table, from hand-made timings."""

from __future__ import annotations

import pytest

from hevems_cli.bench import sdp


def test_ratio_is_taken_within_each_repeat_from_the_median_sweeps():
    # repeat 1: numba median 2 ms, numpy median 20 ms -> 10; repeat 2: 4 and 20 -> 5; repeat 3: 1 and 30 -> 30
    numba_s = [[0.001, 0.002, 0.009], [0.004, 0.004, 0.005], [0.001, 0.001, 0.001]]
    numpy_s = [[0.02, 0.02], [0.01, 0.03], [0.03]]
    fig = sdp.sweep_figures(numba_s, numpy_s)
    assert fig["numba_s"] == pytest.approx([0.002, 0.004, 0.001])
    assert fig["numpy_s"] == pytest.approx([0.02, 0.02, 0.03])
    assert fig["ratios"] == pytest.approx([10.0, 5.0, 30.0])
    # the median ratio is not the ratio of the medians (20 ms / 2 ms = 10 here too, so check the range)
    assert fig["ratio"]["median"] == pytest.approx(10.0)
    assert (fig["ratio"]["min"], fig["ratio"]["max"]) == pytest.approx((5.0, 30.0))
    assert fig["ratio"]["n"] == 3


def test_sweep_figures_need_one_list_per_repeat_for_each_kernel():
    with pytest.raises(ValueError):
        sdp.sweep_figures([[0.001]], [[0.01], [0.02]])
    with pytest.raises(ValueError):
        sdp.sweep_figures([], [])


SIZE = {"states": 209, "soc_points": 141, "action_points": 59, "feasible": 424410, "numba_sweeps": 20,
        "numpy_sweeps": 3}
SAME = {"max_abs_diff_J_g": 0.0, "max_abs_diff_EJ_g": 1e-12, "policy_agree": 1.0, "finite_J": 1.0}


def test_sweep_table_shows_ms_per_sweep_and_the_ratio_on_the_numba_row():
    fig = sdp.sweep_figures([[0.010], [0.012], [0.008]], [[0.100], [0.090], [0.120]])
    lines = sdp.sweep_table(fig, SIZE, SAME)
    assert lines[0].startswith("209 driving states x 141 SoC x 59 engine powers, 424,410 feasible")
    numba_row, numpy_row = lines[2].split(), lines[3].split()
    # ms per sweep: median [min, max] of 10, 12, 8 ms; ratios 10, 7.5, 15
    assert numba_row[:6] == ["numba", "20", "10.00", "[8.00,", "12.00]", "10.0"]
    assert numba_row[6:] == ["[7.5,", "15.0]"]
    assert numpy_row == ["numpy", "3", "100.00", "[90.00,", "120.00]", "1.0"]
    assert "max |J'_numba - J'_numpy| = 0 g" in lines[4] and "100.00% of (state, SoC)" in lines[4]


E2E = {"command": "hev sdp sdp.cache_dir=<new empty folder>", "numba_cache": "warm", "wall_s": 41.04, "stage_s": 30.0, "iterations": 1130,
       "kernel_s": 8.8, "residual_g": 6.04e-05, "error_bound_g": 0.09, "converged": True}


@pytest.mark.parametrize(("wall_s", "verdict"), [(41.04, "True"), (60.0, "True"), (60.5, "False")])
def test_end_to_end_row_judges_the_60_s_target(wall_s, verdict):
    lines = sdp.end_to_end_lines([{**E2E, "wall_s": wall_s}], sdp.TARGET_S)
    assert len(lines) == 3 and lines[0] == "command: hev sdp sdp.cache_dir=<new empty folder>"
    head, row = lines[1].split(), lines[2].split()
    assert head == ["numba", "cache", "wall_s", "target", "sweeps", "vi_s", "residual_g", "bound_g", "converged",
                    "stage_s"]
    assert row == ["warm", f"{wall_s:.1f}", verdict, "(<=", "60", "s)", "1130", "8.8", "6.04e-05", "0.090", "True",
                   "30.0"]


def test_end_to_end_has_one_row_per_run_and_no_verdict_without_a_target():
    lines = sdp.end_to_end_lines([{**E2E, "numba_cache": "cold", "wall_s": 70.2}, E2E], None)
    assert len(lines) == 4
    assert lines[2].split()[:3] == ["cold", "70.2", "-"] and lines[3].split()[:3] == ["warm", "41.0", "-"]
    # the columns line up with the header: each row as wide as it
    assert {len(ln) for ln in lines[1:]} == {len(lines[1])}
