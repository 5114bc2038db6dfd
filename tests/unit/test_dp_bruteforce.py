"""DP against exhaustive enumeration of every action sequence on tiny problems.

Six steps of UDDS, four engine powers (0, 10, 20, 30 kW): 4^6 = 4096 sequences, each scored by
the model itself (`powertrain.step_outcome` + `stage_cost`), independently of the DP tables.

What DP can promise depends on the interpolation of the cost-to-go, so each test compares with
what holds exactly:
- linear terminal cost and no delta term: every J_k is exactly linear in SoC, linear
  interpolation is exact, so DP's value and its trajectory equal the brute-force optimum;
- delta term (free end, or a hard band): DP's trajectory is one of the enumerated sequences, so
  brute force <= DP exactly, and DP exceeds it by at most an interpolation bound derived below.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np
import pytest

from hevems_cli.configs.common import ProblemConfig
from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.cycles import Cycle
from hevems_cli.dp.problem import Terminal, make_terminal
from hevems_cli.dp.solver import Solver
from hevems_cli.model import powertrain
from hevems_cli.model.api import prepare_steps

PE_W = (0.0, 10000.0, 20000.0, 30000.0)
N_STEPS = 6
SOC0 = 0.6


def _slice(steps, k0, n):
    sl = slice(k0, k0 + n)
    cut = {f: getattr(steps, f)[sl] for f in ("time_s", "dt_s", "v0_mps", "v1_mps", "vbar_mps", "accel_mps2",
                                               "force_n", "p_demand_w", "p_demand_requested_w")}
    return replace(steps, **cut, distance_m=float(np.sum(cut["vbar_mps"] * cut["dt_s"])))


@pytest.fixture(scope="module")
def tiny(pt):
    """The first 6-step window of UDDS with one braking step and >= 3 feasible powers elsewhere."""
    steps = prepare_steps(pt, Cycle.standard("udds"))
    out = powertrain.new_split_buffer()
    for k0 in range(steps.n - N_STEPS):
        w = _slice(steps, k0, N_STEPS)
        braking = int(np.sum(w.p_demand_w <= 0.0))
        rich = all(
            sum(powertrain.step_outcome(pt, w.vbar_mps[k], w.force_n[k], w.p_demand_w[k], w.dt_s[k], pe, SOC0, out)[0]
                for pe in PE_W) >= 3
            for k in range(N_STEPS) if w.p_demand_w[k] > 0.0
        )
        if braking == 1 and rich:
            return w
    pytest.fail("no suitable 6-step window in UDDS")


@dataclass
class Enumerated:
    cost: np.ndarray  # running cost of each feasible sequence
    soc_final: np.ndarray


def enumerate_sequences(pt, steps, soc_ref, delta) -> Enumerated:
    """Depth-first over all 4^N sequences, prefixes shared; infeasible prefixes are cut."""
    out = powertrain.new_split_buffer()
    costs, finals = [], []

    def walk(k, soc, cost):
        if k == steps.n:
            costs.append(cost)
            finals.append(soc)
            return
        for pe in PE_W:
            ok, nxt, fuel = powertrain.step_outcome(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k],
                                           steps.dt_s[k], pe, soc, out)
            if ok:
                walk(k + 1, nxt, cost + powertrain.stage_cost(fuel, nxt, soc_ref, delta))

    walk(0, SOC0, 0.0)
    return Enumerated(np.array(costs), np.array(finals))


class LinearTerminal(Terminal):
    """phi(SoC_N) = lam * (soc_hi - SoC_N): with delta = 0 every J_k is then linear in SoC."""

    def __init__(self, lam, soc_hi):
        super().__init__("free", 0.0, 0.0, 0.0)
        object.__setattr__(self, "lam", lam)
        object.__setattr__(self, "soc_hi", soc_hi)

    def cost(self, soc):
        return self.lam * (self.soc_hi - np.asarray(soc, dtype=float))

    def grid_value(self, soc):
        return self.cost(soc)


def _grid(step):
    # wide enough that nothing reachable from 0.6 in 6 steps comes near the grid's ends
    return DPGridConfig(soc_min=0.5, soc_max=0.7, soc_step=step, pe_step_w=10000.0, pe_max_w=30000.0,
                        progress=False, cache=False)


def test_linear_terminal_dp_equals_brute_force(pt, tiny):
    lam, soc_hi = 450.0, 0.7  # g per unit SoC: close to the fuel value of SoC, so the optimum mixes
    enum = enumerate_sequences(pt, tiny, soc_ref=0.6, delta=0.0)
    total = enum.cost + lam * (soc_hi - enum.soc_final)
    best = float(total.min())
    assert len(total) > 100
    solver = Solver(pt, tiny, ProblemConfig(soc_initial=SOC0, delta=0.0), _grid(1e-3))
    res = solver.solve(LinearTerminal(lam, soc_hi))
    # exact: linear interpolation of a linear cost-to-go
    assert res.cost_to_go_s == pytest.approx(best, abs=1e-9)
    assert res.cost_total == pytest.approx(best, abs=1e-9)
    assert set(np.round(res.pe_w, 6)) <= set(PE_W)
    second = _runner_up(total)
    print(f"brute force best {best:.6f} g, runner-up {second:.6f} g, DP {res.cost_total:.6f} g")


def _runner_up(costs):
    return float(np.sort(np.unique(np.round(costs, 9)))[1])


def _interp_bound(pt, steps, delta, h):
    """Bound on how far DP's trajectory cost can exceed the exact optimum (grid step h).

    Where every step's penalty is active, J_k(s) = delta (N-k) s^2 + P_k(s), P_k the minimum of
    lines whose slopes differ by at most 2 delta sum_t t D <= delta D (N-k)(N-k+1), D the largest
    spread of SoC change between two feasible actions in a step. Linear interpolation errs by at
    most delta (N-k) h^2 / 4 on the quadratic and D_slope h / 4 at a kink of P_k; the grid values
    carry the errors of the later stages, and each forward decision can lose twice the error of
    its cost-to-go, so the trajectory loses at most 2 sum_k sum_{t>=k} eps_t.
    Returns (that bound, sum_t eps_t: the bound on the error of the predicted J_0(SoC_0)).
    """
    out = powertrain.new_split_buffer()
    spread = 0.0
    for k in range(steps.n):
        d = [powertrain.step_outcome(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k], steps.dt_s[k], pe,
                            SOC0, out)[1] - SOC0
             for pe in PE_W
             if powertrain.step_outcome(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k], steps.dt_s[k], pe,
                               SOC0, out)[0]]
        spread = max(spread, max(d) - min(d))
    n = steps.n
    eps = [max(delta * r * h * h / 4.0, delta * spread * r * (r + 1) * h / 4.0) for r in range(1, n + 1)]
    return 2.0 * sum(sum(eps[: n - k]) for k in range(n)), sum(eps)


def test_delta_term_free_end_within_interpolation_bound(pt, tiny):
    # soc_ref above everything reachable: the delta term is active at every step
    soc_ref, delta, h = 0.65, 500.0, 1e-5
    enum = enumerate_sequences(pt, tiny, soc_ref=soc_ref, delta=delta)
    best = float(enum.cost.min())
    problem = ProblemConfig(soc_initial=SOC0, soc_ref=soc_ref, delta=delta)
    cfg = replace(_grid(h), terminal="free")
    res = Solver(pt, tiny, problem, cfg).solve(make_terminal(cfg, problem))
    bound, value_bound = _interp_bound(pt, tiny, delta, h)
    print(f"brute force {best:.6f} g, DP {res.cost_total:.6f} g, gap {res.cost_total - best:.2e}, bound {bound:.2e}")
    assert abs(res.cost_to_go_s - best) <= value_bound  # the backward pass's own prediction
    assert res.cost_total >= best - 1e-9  # DP's trajectory is one of the enumerated sequences
    assert res.cost_total <= best + bound
    # the bound is below the runner-up's excess, so only the optimal sequence passes
    assert bound < _runner_up(enum.cost) - best


def test_hard_band_within_bound_and_satisfied(pt, tiny):
    soc_ref, delta, h = 0.6, 500.0, 1e-5
    enum = enumerate_sequences(pt, tiny, soc_ref=soc_ref, delta=delta)
    free_best_final = float(enum.soc_final[np.argmin(enum.cost)])
    # a band the unconstrained optimum misses, wide enough that the reachable set stays one interval
    target, tol = free_best_final + 0.004, 0.002
    inside = np.abs(enum.soc_final - target) <= tol
    assert inside.any() and not inside[np.argmin(enum.cost)]
    gaps = np.diff(np.sort(enum.soc_final))
    assert gaps.max() < 2 * tol  # precondition of the bound: reachable final SoCs leave no hole wider than the band
    best = float(enum.cost[inside].min())
    problem = ProblemConfig(soc_initial=SOC0, soc_ref=soc_ref, delta=delta)
    cfg = replace(_grid(h), terminal="hard", terminal_soc=target, terminal_tol=tol)
    res = Solver(pt, tiny, problem, cfg).solve(make_terminal(cfg, problem))
    bound, value_bound = _interp_bound(pt, tiny, delta, h)
    print(f"band [{target - tol:.5f}, {target + tol:.5f}]: brute force {best:.6f} g, DP {res.cost_total:.6f} g, "
          f"SoC_N {res.soc[-1]:.6f}, bound {bound:.2e}")
    assert abs(res.soc[-1] - target) <= tol + 1e-8
    assert abs(res.cost_to_go_s - best) <= value_bound
    assert best - 1e-9 <= res.cost_total <= best + bound
    assert bound < _runner_up(enum.cost[inside]) - best


def test_numpy_reference_agrees_on_tiny_problem(pt, tiny):
    problem = ProblemConfig(soc_initial=SOC0, soc_ref=0.6, delta=500.0)
    cfg = replace(_grid(1e-4), terminal="hard", terminal_soc=0.6013, terminal_tol=0.0007)
    term = make_terminal(cfg, problem)
    j_nb, k_nb = Solver(pt, tiny, problem, cfg).backward(term)
    j_np, k_np = Solver(pt, tiny, problem, replace(cfg, kernel="numpy")).backward(term)
    assert np.array_equal(np.isfinite(j_nb), np.isfinite(j_np))
    fin = np.isfinite(j_nb)
    # 1e-9 g, relative 1e-12 where the exact penalty makes values ~1e6 g (summation order differs)
    np.testing.assert_allclose(j_nb[fin], j_np[fin], rtol=1e-12, atol=1e-9)
    assert np.array_equal(np.isnan(k_nb), np.isnan(k_np))
    np.testing.assert_allclose(k_nb[~np.isnan(k_nb)], k_np[~np.isnan(k_np)], rtol=1e-12, atol=1e-9)
    assert not np.isnan(j_nb).any()
    assert np.isfinite(k_nb[:, 0]).any()  # the band's lower edge is a knot: the knot code ran


def test_tiny_window_is_not_degenerate(pt, tiny):
    """The enumeration has real choices: several feasible powers with different costs per step."""
    enum = enumerate_sequences(pt, tiny, soc_ref=0.6, delta=500.0)
    assert len(enum.cost) >= 3 ** (N_STEPS - 1)
    assert np.ptp(enum.cost) > 1.0
    assert len(np.unique(np.round(enum.soc_final, 9))) > 100
    print(f"{len(enum.cost)} feasible sequences, cost {enum.cost.min():.3f}-{enum.cost.max():.3f} g")


def test_braking_step_in_window_collapses_to_one_action(pt, tiny):
    solver = Solver(pt, tiny, ProblemConfig(), _grid(1e-3))
    t = solver.tables
    for k in range(tiny.n):
        acts = t.act_idx[t.act_ptr[k]:t.act_ptr[k + 1]]
        if tiny.p_demand_w[k] <= 0.0:
            assert list(acts) == [0]
        else:
            assert len(acts) >= 3


def test_sequence_count_matches_itertools(pt, tiny):
    """The depth-first enumeration visits exactly the feasible members of itertools.product."""
    out = powertrain.new_split_buffer()
    count = 0
    for seq in itertools.product(PE_W, repeat=N_STEPS):
        soc, ok = SOC0, True
        for k, pe in enumerate(seq):
            ok, soc, _ = powertrain.step_outcome(pt, tiny.vbar_mps[k], tiny.force_n[k], tiny.p_demand_w[k], tiny.dt_s[k],
                                        pe, soc, out)
            if not ok:
                break
        count += bool(ok)
    assert count == len(enumerate_sequences(pt, tiny, 0.6, 500.0).cost)
