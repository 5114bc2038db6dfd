"""The numba kernel against the numpy reference, the model, and the recursion's own definition."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numba import njit

from hevems_cli.configs.common import ProblemConfig, VehicleConfig
from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.cycles import Cycle
from hevems_cli.dp import solve
from hevems_cli.dp.kernel import constant_transition
from hevems_cli.dp.problem import make_terminal
from hevems_cli.dp.reference import interp_ctg_numpy
from hevems_cli.dp.solver import Solver
from hevems_cli.errors import HevError
from hevems_cli.model import powertrain
from hevems_cli.model.api import evaluate_actions, prepare_steps, step_table
from hevems_cli.model.build import build_powertrain

FAST = DPGridConfig(progress=False, cache=False)


def _head(steps, n):
    sl = slice(0, n)
    cut = {f: getattr(steps, f)[sl] for f in ("time_s", "dt_s", "v0_mps", "v1_mps", "vbar_mps", "accel_mps2",
                                               "force_n", "p_demand_w", "p_demand_requested_w")}
    return replace(steps, **cut, distance_m=float(np.sum(cut["vbar_mps"] * cut["dt_s"])))


def _compare(pt, steps, cfg, problem):
    term = make_terminal(cfg, problem)
    j_nb, k_nb = Solver(pt, steps, problem, cfg).backward(term)
    j_np, k_np = Solver(pt, steps, problem, replace(cfg, kernel="numpy")).backward(term)
    assert not np.isnan(j_nb).any() and not np.isnan(j_np).any()
    assert np.array_equal(np.isfinite(j_nb), np.isfinite(j_np))
    fin = np.isfinite(j_nb)
    # 1e-9 g, or 1e-12 relative where the hard band's exact penalty makes values ~1e6 g
    np.testing.assert_allclose(j_nb[fin], j_np[fin], rtol=1e-12, atol=1e-9)
    assert np.array_equal(np.isnan(k_nb), np.isnan(k_np))
    np.testing.assert_allclose(k_nb[~np.isnan(k_nb)], k_np[~np.isnan(k_np)], rtol=1e-12, atol=1e-9)
    return j_nb, k_nb


def test_numba_matches_numpy_constant_battery(pt, udds):
    steps = _head(udds, 400)
    J, knots = _compare(pt, steps, FAST, ProblemConfig())
    assert np.isinf(J).any()  # states the model cannot serve (SoC floor at high demand) are +inf
    assert (~np.isnan(knots[:, 0])).sum() > 100  # the band's reachable interval was tracked


def test_numba_matches_numpy_table_battery():
    pt = build_powertrain(VehicleConfig(name="prius_battery_table", battery_model="table"))
    steps = _head(prepare_steps(pt, Cycle.standard("udds")), 250)
    _compare(pt, steps, replace(FAST, soc_step=0.005, pe_step_w=1000.0), ProblemConfig())


@njit
def _transitions_agree(pt, pb, dsoc, dt, braking, socs):
    """(pairs checked, pairs with the regen cap active); -1 at the first disagreement."""
    checked = 0
    capped = 0
    for k in range(pb.shape[0]):
        for j in range(pb.shape[1]):
            for s in socs:
                ref = powertrain.battery_step(pt, pb[k, j], s, dt[k], braking[k])
                got = constant_transition(s, dsoc[k, j], braking[k], pt.soc_min, pt.soc_max)
                if ref[0] != got[0] or ref[1] != got[1]:
                    return -1, 0
                checked += 1
                if braking[k] and s + dsoc[k, j] > pt.soc_max:
                    capped += 1
    return checked, capped


def test_constant_transition_is_battery_step(pt, udds):
    """The kernels' SoC update equals the model's battery_step bit for bit (regen cap included)."""
    pe = np.arange(0.0, 57000.0 + 1, 5000.0)
    _, pb, ok, dsoc = step_table(pt, udds, pe)
    socs = np.concatenate([np.linspace(0.2, 0.9, 141), [0.8995, 0.89999, 0.9]])
    braking = udds.p_demand_w <= 0.0
    checked, capped = _transitions_agree(pt, pb, dsoc, udds.dt_s, braking, socs)
    assert checked == pb.size * len(socs)
    assert capped > 100  # the regen cap was exercised
    print(f"{checked} transitions checked, {capped} with the regen cap")


def test_braking_steps_are_one_action(pt, udds):
    pe = np.arange(0.0, 57000.0 + 1, 500.0)
    fuel, pb, ok, dsoc = step_table(pt, udds, pe)
    braking = udds.p_demand_w <= 0.0
    # the model turns the engine off on every braking step whatever is asked
    assert np.all(fuel[braking] == 0.0)
    assert np.all(pb[braking] == pb[braking][:, :1])
    t = Solver(pt, udds, ProblemConfig(), FAST).tables
    for k in np.flatnonzero(braking):
        assert list(t.act_idx[t.act_ptr[k]:t.act_ptr[k + 1]]) == [0]


def test_forward_pass_reminimises_at_actual_soc(pt, udds):
    """Each chosen action is an argmin of stage cost + interpolated J_{k+1} at the actual SoC."""
    steps = _head(udds, 300)
    problem = ProblemConfig()
    solver = Solver(pt, steps, problem, FAST)
    res = solver.solve(make_terminal(FAST, problem), keep_value=True)
    g, t = solver.grid, solver.tables
    out = powertrain.new_split_buffer()
    off_grid = 0
    for k in range(steps.n):
        soc = res.soc[k]
        off_grid += abs((soc - g.soc0) / g.dsoc - round((soc - g.soc0) / g.dsoc)) > 1e-6
        costs = []
        for j in t.act_idx[t.act_ptr[k]:t.act_ptr[k + 1]]:
            ok, nxt, fuel = powertrain.step_outcome(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k],
                                           steps.dt_s[k], g.pe_w[j], soc, out)
            if ok:
                jn = interp_ctg_numpy(res.value[k + 1], g.soc0, g.dsoc, np.array([nxt]), res.knots[k + 1])[0]
                costs.append((powertrain.stage_cost(fuel, nxt, problem.soc_ref, problem.delta) + jn, g.pe_w[j]))
        best = min(c for c, _ in costs)
        chosen = [c for c, p in costs if p == res.pe_w[k]]
        assert chosen and chosen[0] <= best + 1e-9
    assert off_grid > steps.n // 2  # the SoC really is between grid points: no nearest-grid lookup


def test_trajectory_is_the_models(pt, udds):
    res = solve(pt, udds, ProblemConfig(), FAST)
    again = evaluate_actions(pt, udds, res.pe_w, 0.6, 0.6, 500.0)
    np.testing.assert_array_equal(again["soc_next"].to_numpy(), res.soc[1:])
    np.testing.assert_array_equal(again["fuel_g"].to_numpy(), res.trajectory["fuel_g"].to_numpy())
    assert res.trajectory["feasible"].all()
    assert res.cost_total == pytest.approx(float(again["cost"].sum()) + res.terminal_cost, abs=1e-9)
    assert res.figures["fuel_g"] == pytest.approx(float(again["fuel_g"].sum()), abs=1e-9)
    assert abs(res.soc[-1] - 0.6) <= 0.005 + 1e-8
    assert res.forward_fallbacks == 0


def test_terminal_modes(pt, udds):
    steps = _head(udds, 500)
    problem = ProblemConfig()
    free = solve(pt, steps, problem, replace(FAST, terminal="free"))
    soft0 = solve(pt, steps, problem, replace(FAST, terminal="soft", terminal_weight_g=0.0))
    assert soft0.cost_total == free.cost_total and np.array_equal(soft0.pe_w, free.pe_w)  # same problem
    soft = solve(pt, steps, problem, replace(FAST, terminal="soft", terminal_weight_g=1e4))
    assert soft.terminal_cost == pytest.approx(1e4 * (soft.soc[-1] - 0.6) ** 2)
    hard = solve(pt, steps, problem, replace(FAST, terminal="hard", terminal_soc=0.61, terminal_tol=0.002))
    assert abs(hard.soc[-1] - 0.61) <= 0.002 + 1e-8
    assert not abs(free.soc[-1] - 0.61) <= 0.002  # the band really constrained the solution
    assert hard.cost_total > free.cost_total


def test_unreachable_band_is_an_error(pt, udds):
    with pytest.raises(HevError, match="terminal condition"):
        solve(pt, _head(udds, 60), ProblemConfig(), replace(FAST, terminal_soc=0.8, terminal_tol=0.001))


@pytest.mark.parametrize("change, match", [
    ({"soc_step": 0.003}, "does not divide"),
    ({"terminal": "sometimes"}, "dp.terminal"),
    ({"kernel": "cuda"}, "dp.kernel"),
    ({"pe_step_w": 0.0}, "pe_step_w"),
    ({"soc_min": 0.7, "soc_max": 0.5}, "soc_min"),
])
def test_bad_settings_are_one_line_errors(pt, udds, change, match):
    with pytest.raises(HevError, match=match) as exc:
        solve(pt, _head(udds, 10), ProblemConfig(), replace(FAST, **change))
    assert "\n" not in str(exc.value)


def test_soc_initial_outside_grid_is_an_error(pt, udds):
    with pytest.raises(HevError, match="soc_initial"):
        solve(pt, _head(udds, 10), ProblemConfig(soc_initial=0.95), FAST)
