"""DP on whole cycles: no feasible controller tried beats it at the same final SoC, its optimum
settles as the grids are refined, and its UDDS figure is plausible."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hevems_cli.configs.common import ProblemConfig
from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.configs.simulate import RuleControllerConfig
from hevems_cli.controllers.rule import rule_policy
from hevems_cli.dp import fuel_at_final_soc, fuel_vs_final_soc, solve, tradeoff_slope
from hevems_cli.model.api import evaluate_actions, rollout, trajectory_figures

CFG = DPGridConfig(progress=False, cache=False)
BAND = 0.001  # DP's final SoC is pinned to [s, s + 2 BAND] above the other controller's s


def _pinned(pt, steps, problem, socs):
    """DP fuel with SoC_N in [s, s + 2 BAND] for each s: at least the energy the other kept."""
    return fuel_vs_final_soc(pt, steps, problem, CFG, [s + BAND for s in socs], tol=BAND, progress=False)


def test_udds_charge_sustaining_fuel_is_plausible(pt, udds):
    res = solve(pt, udds, ProblemConfig(), CFG)
    f = res.figures
    print(f"UDDS DP: {f['fuel_g']:.1f} g, {f['fuel_l_per_100km']:.3f} L/100 km, {f['mpg']:.1f} mpg, "
          f"SoC_N {f['soc_final']:.4f}, kernel {res.kernel_s:.3f} s")
    assert 2.3 <= f["fuel_l_per_100km"] <= 3.5
    assert abs(f["soc_final"] - 0.6) <= 0.005 + 1e-8
    assert res.steps == 1369 and res.soc_points == 701 and res.action_points == 115


def test_dp_beats_rule_at_the_rules_final_soc(pt, udds):
    rule = rollout(pt, udds, rule_policy(RuleControllerConfig(), udds, pt.pe_max_w), 0.6, 0.6, 500.0)
    rf = trajectory_figures(rule, udds.distance_m, 0.74)
    assert rule["feasible"].all()
    # fuel objective (delta = 0): fuel is what is compared
    fuel_dp = _pinned(pt, udds, ProblemConfig(delta=0.0), [rf["soc_final"]]).iloc[0]
    # the stage's own objective (delta = 500): compare costs, which is what DP minimises
    cost_dp = _pinned(pt, udds, ProblemConfig(), [rf["soc_final"]]).iloc[0]
    print(f"rule {rf['fuel_g']:.1f} g (cost {rf['cost_total']:.1f}) at SoC_N {rf['soc_final']:.4f}; "
          f"DP {fuel_dp.fuel_g:.1f} g at {fuel_dp.soc_final:.4f} ({fuel_dp.fuel_g / rf['fuel_g']:.1%} of the rule's "
          f"fuel); DP cost {cost_dp.cost_total:.1f}")
    assert fuel_dp.feasible and fuel_dp.soc_final >= rf["soc_final"]
    assert fuel_dp.fuel_g <= rf["fuel_g"]
    assert cost_dp.cost_total <= rf["cost_total"]


def test_dp_beats_random_feasible_policies(pt, udds):
    rng = np.random.default_rng(20240604)
    trajectories = []
    for _ in range(4):  # random rule parameters: competitive controllers
        rc = RuleControllerConfig(p_on_w=rng.uniform(2e3, 15e3), soc_low=rng.uniform(0.5, 0.6),
                                  soc_target=rng.uniform(0.55, 0.65), k_soc_w=rng.uniform(5e3, 4e4))
        trajectories.append(rollout(pt, udds, rule_policy(rc, udds, pt.pe_max_w), 0.6, 0.6, 500.0))
    for _ in range(3):  # random engine power each step, projected to feasibility by the model
        on = rng.random(udds.n) < rng.uniform(0.2, 0.6)
        pe = np.where(on, rng.uniform(0.0, 40e3, udds.n), 0.0)
        trajectories.append(evaluate_actions(pt, udds, pe, 0.6, 0.6, 500.0))
    figs = [trajectory_figures(t, udds.distance_m, 0.74) for t in trajectories
            if t["feasible"].all()]
    assert len(figs) >= 5
    dp = _pinned(pt, udds, ProblemConfig(delta=0.0), [f["soc_final"] for f in figs])
    for f, (_, d) in zip(figs, dp.iterrows(), strict=True):
        print(f"policy {f['fuel_g']:.1f} g at SoC_N {f['soc_final']:.4f}  DP {d.fuel_g:.1f} g at {d.soc_final:.4f}")
        assert d.feasible and d.soc_final >= f["soc_final"] - 1e-12
        assert d.fuel_g <= f["fuel_g"]


def test_grid_refinement_settles(pt, udds):
    """Halving both grid steps changes the optimal cost by less each time (UDDS, hard band)."""
    rows = []
    for soc_step, pe_step in [(0.004, 2000.0), (0.002, 1000.0), (0.001, 500.0), (0.0005, 250.0)]:
        r = solve(pt, udds, ProblemConfig(), replace(CFG, soc_step=soc_step, pe_step_w=pe_step))
        rows.append((soc_step, pe_step, r.soc_points, r.action_points, r.figures["fuel_g"], r.cost_total,
                     r.kernel_s))
    print("\nsoc_step  pe_step_w  S     A    fuel_g    cost_total  change    kernel_s")
    for i, (ss, ps, s, a, fuel, cost, ks) in enumerate(rows):
        change = "" if i == 0 else f"{cost - rows[i - 1][5]:+.4f}"
        print(f"{ss:<8}  {ps:<9.0f}  {s:<4}  {a:<3}  {fuel:8.3f}  {cost:10.4f}  {change:8}  {ks:.3f}")
    changes = [abs(rows[i][5] - rows[i - 1][5]) for i in range(1, len(rows))]
    assert all(b < a for a, b in zip(changes, changes[1:], strict=False))


def test_fuel_vs_final_soc(pt, udds):
    df = fuel_vs_final_soc(pt, udds, ProblemConfig(delta=0.0), CFG, [0.58, 0.6, 0.62], progress=False)
    assert df["feasible"].all()
    assert np.all(np.abs(df["soc_final"] - df["soc_target"]) <= CFG.tradeoff_tol + 1e-8)
    assert np.all(np.diff(df["fuel_g"].to_numpy()) > 0)  # more charge left costs more fuel
    slope = tradeoff_slope(df)
    print(f"UDDS fuel vs final SoC: {slope:.1f} g per unit SoC")
    assert slope > 0
    # interpolation between the pinned points reproduces them
    for _, r in df.iterrows():
        assert fuel_at_final_soc(df, r.soc_final) == pytest.approx(r.fuel_g)
