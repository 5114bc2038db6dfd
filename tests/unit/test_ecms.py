"""Adaptive ECMS (controller=ecms): the per-step argmin, optimality against DP (the CLI contract:
tests/integration/test_ecms_cli.py).

DP references are DP with the final SoC pinned (`dp.fuel_vs_final_soc`, band +-PIN_TOL) at the
controller's own final SoC and at SoC_0, so no fuel-final-SoC curve is interpolated; the at most
PIN_TOL of SoC between the pinned and the wanted final SoC is bridged with lambda_0 (an error of
PIN_TOL * |dF/dSoC - lambda_0|, below 0.01 g here).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hevems_cli.configs.common import ProblemConfig, VehicleConfig
from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.configs.simulate import EcmsConfig
from hevems_cli.controllers.ecms import (
    check_ecms_config,
    ecms_engine_power,
    ecms_lambda,
    ecms_policy,
    resolve_lambda0,
)
from hevems_cli.cycles import Cycle
from hevems_cli.dp import fuel_vs_final_soc, tradeoff_slope
from hevems_cli.errors import HevError
from hevems_cli.model import powertrain
from hevems_cli.model.api import prepare_steps, rollout
from hevems_cli.model.build import build_powertrain
from hevems_cli.model.equivalence_factor import kinetic_soc_per_m2ps2

PIN_TOL = 2e-4
# docs/dp.md "Grid refinement": the default DP grid's cost is within 0.1 % of the finest grid's,
# so DP's own answer may be up to that much above the optimum a finer-grained policy can reach
DP_GRID_TOL = 1e-3
DP_GRID = DPGridConfig(progress=False, cache=False, plots=False)


def _steps(pt, name):
    return prepare_steps(pt, Cycle.standard(name))


def _run(pt, steps, cfg, problem):
    traj = rollout(pt, steps, ecms_policy(cfg, pt, steps, problem), problem.soc_initial, problem.soc_ref,
                   problem.delta)
    return float(traj["fuel_g"].sum()), float(traj["soc_next"].iloc[-1]), float(traj["cost"].sum()), traj


def _dp_pinned(pt, steps, problem, soc_final, lam):
    """(fuel g, Eq. 10 cost) of DP ending at `soc_final`, bridged from DP's band with `lam`."""
    row = fuel_vs_final_soc(pt, steps, problem, DP_GRID, [soc_final], tol=PIN_TOL).iloc[0]
    assert row["feasible"]
    shift = lam * (soc_final - float(row["soc_final"]))
    return float(row["fuel_g"]) + shift, float(row["cost_total"]) + shift


def _dp_slope(pt, steps, problem):
    s0 = problem.soc_initial
    return tradeoff_slope(fuel_vs_final_soc(pt, steps, problem, DP_GRID, [s0 - 0.02, s0, s0 + 0.02]))


# ---------------------------------------------------------------- (1) theory: constant lambda = DP


def test_constant_lambda_from_dp_slope_matches_dp_on_constant_voc(pt):
    """With constant V_oc, dSoC does not depend on SoC, so (Pontryagin) the fuel-optimal control is
    ECMS with a constant lambda equal to the co-state; DP's fuel-final-SoC slope estimates it. ECMS
    minimises fuel alone, so the DP problem it is compared to is the fuel-only one (delta = 0)."""
    problem = ProblemConfig(delta=0.0)
    steps = _steps(pt, "udds")
    lam = _dp_slope(pt, steps, problem)
    cfg = EcmsConfig(lambda0_source="value", lambda0_g_per_soc=lam, k_p=0.0, k_window=0.0)
    fuel, soc_n, _, _ = _run(pt, steps, cfg, problem)
    f_n, _ = _dp_pinned(pt, steps, problem, soc_n, lam)
    f_0, _ = _dp_pinned(pt, steps, problem, problem.soc_initial, lam)
    ecms_corrected = fuel + f_0 - f_n
    assert abs(ecms_corrected - f_0) <= 0.01 * f_0, (ecms_corrected, f_0)


# ---------------------------------------------------------------- (2) DP <= ECMS


@pytest.mark.parametrize("cycle", ["udds", "hwfet", "la92", "nedc"])
@pytest.mark.parametrize("k_p", [0.0, 2000.0])
def test_ecms_never_beats_dp(pt, cycle, k_p):
    """DP is optimal over every policy on its action grid (ECMS uses the same 500 W grid here),
    up to DP's documented grid tolerance. Two invariants: on the fuel-only problem the SoC-corrected
    fuel; on the seed's problem (delta = 500) the Eq. 10 cost at ECMS's own final SoC (DP's fuel
    there includes what it spends to stay above SoC_ref, which ECMS need not, so fuel alone is not
    bounded by DP's fuel on that problem)."""
    steps = _steps(pt, cycle)
    cfg = EcmsConfig(k_p=k_p, grid_step_w=DP_GRID.pe_step_w)
    lam = resolve_lambda0(cfg, pt, ProblemConfig())
    fuel_only = ProblemConfig(delta=0.0)
    fuel, soc_n, _, _ = _run(pt, steps, cfg, fuel_only)
    f_n, _ = _dp_pinned(pt, steps, fuel_only, soc_n, lam)
    assert fuel >= f_n * (1.0 - DP_GRID_TOL), (fuel, f_n)

    seed = ProblemConfig()
    _, soc_n, cost, _ = _run(pt, steps, cfg, seed)
    _, c_n = _dp_pinned(pt, steps, seed, soc_n, lam)
    assert cost >= c_n * (1.0 - DP_GRID_TOL), (cost, c_n)


# ---------------------------------------------------------------- (3) the argmin is a brute force


def _brute_force(pt, k, steps, soc, lam, grid_w, hard, soc_low, soc_high):
    out = powertrain.new_split_buffer()
    best, best_j, kept, kept_j = -1.0, math.inf, -1.0, math.inf
    n = int(math.ceil(pt.pe_max_w / grid_w - 1e-9))
    for pe in [min(i * grid_w, pt.pe_max_w) for i in range(n + 1)]:
        ok, nxt, fuel = powertrain.step_outcome(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k],
                                       steps.dt_s[k], pe, soc, out)
        if ok:
            j = fuel - lam * (nxt - soc)
            if j < best_j:
                best, best_j = pe, j
            inside = min(soc, soc_low) <= nxt <= max(soc, soc_high)
            if inside and j < kept_j:
                kept, kept_j = pe, j
    return kept if hard and kept >= 0 else best


@pytest.mark.parametrize("grid_w, hard", [(250.0, False), (700.0, False), (250.0, True)])
def test_chosen_power_is_the_brute_force_argmin(pt, grid_w, hard):
    steps = _steps(pt, "wltc_class3b")
    rng = np.random.default_rng(7)
    traction = np.flatnonzero(steps.p_demand_w > 0)
    out = powertrain.new_split_buffer()
    for k in rng.choice(traction, 40, replace=False):
        soc = float(rng.uniform(0.45, 0.75))
        lam = float(rng.uniform(0.0, 900.0))
        got = ecms_engine_power(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k], steps.dt_s[k],
                                soc, lam, grid_w, hard, 0.55, 0.65, out)
        assert got == _brute_force(pt, k, steps, soc, lam, grid_w, hard, 0.55, 0.65), (k, soc, lam)


def test_lambda_adapts_to_soc():
    """lambda = lambda_0 + k_p (SoC_ref - SoC), plus k_window beyond the window (hand values)."""
    args = (300.0, 1000.0, 0.6, 10000.0, 0.5, 0.7)
    assert ecms_lambda(0.6, *args) == pytest.approx(300.0)
    assert ecms_lambda(0.55, *args) == pytest.approx(350.0)
    assert ecms_lambda(0.45, *args) == pytest.approx(300.0 + 150.0 + 500.0)
    assert ecms_lambda(0.75, *args) == pytest.approx(300.0 - 150.0 - 500.0)


def test_rollout_keeps_the_chosen_power_and_the_hard_window_holds(pt):
    steps = _steps(pt, "udds")
    cfg = EcmsConfig(hard_window=True, soc_low=0.58, soc_high=0.62, k_p=0.0, k_window=0.0)
    _, _, _, traj = _run(pt, steps, cfg, ProblemConfig())
    traction = traj["p_demand_w"].to_numpy() > 0
    # chosen powers are feasible at the actual SoC, so the model's projection leaves them alone
    np.testing.assert_array_equal(traj["p_engine_w"].to_numpy()[traction],
                                  traj["p_engine_requested_w"].to_numpy()[traction])
    # regen on braking steps may push SoC up (the engine is off there); traction steps never leave
    soc_next = traj["soc_next"].to_numpy()
    assert soc_next[traction].min() >= 0.58 - 1e-12


def test_kinetic_soc_is_the_vehicles_kinetic_energy_over_the_battery_energy():
    """m v^2 / 2 over Q V_oc, from the vehicle config's own fields (hand calculation)."""
    cfg = replace(VehicleConfig(), battery_voc_v=200.0, battery_capacity_ah=8.0, mass_kg=1500.0)
    # 1500 kg at 20 m/s: 300 kJ; 8 Ah at 200 V: 5.76 MJ
    assert kinetic_soc_per_m2ps2(build_powertrain(cfg)) * 20.0 ** 2 == pytest.approx(300e3 / 5.76e6, rel=1e-12)


def test_kinetic_fraction_lowers_the_price_by_kp_times_the_kinetic_charge(pt):
    """Every step from the same SoC: the chosen power is the argmin at lambda - k_p f c v1^2, so it is
    never above the textbook controller's (the argmin of fuel - lambda dSoC moves down with lambda),
    and equal where the step ends at rest."""
    steps = _steps(pt, "udds")
    base = EcmsConfig(k_window=0.0)
    kin = replace(base, kinetic_fraction=0.6)
    plain, antic = (ecms_policy(c, pt, steps, ProblemConfig()) for c in (base, kin))
    c = kinetic_soc_per_m2ps2(pt)
    out = powertrain.new_split_buffer()
    lower = 0
    for k in np.flatnonzero(steps.p_demand_w > 0):
        soc = 0.6
        lam = ecms_lambda(soc, plain.lambda0_g_per_soc, base.k_p, 0.6, 0.0, base.soc_low, base.soc_high) \
            - base.k_p * 0.6 * c * steps.v1_mps[k] ** 2
        want = ecms_engine_power(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k], steps.dt_s[k], soc,
                                 lam, base.grid_step_w, False, base.soc_low, base.soc_high, out)
        got, ref = antic(k, soc), plain(k, soc)
        assert got == max(want, 0.0)
        assert got <= ref
        lower += got < ref
    assert lower > 0


def test_lambda0_from_dp_is_dp_slope(pt):
    problem = ProblemConfig()
    cfg = EcmsConfig(lambda0_source="dp", lambda0_cycle="hwfet", dp=replace(DP_GRID))
    expected = _dp_slope(pt, _steps(pt, "hwfet"), problem)
    assert resolve_lambda0(cfg, pt, problem) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("bad, needle", [
    (dict(k_p=-1.0), "ecms.k_p"),
    (dict(grid_step_w=0.0), "ecms.grid_step_w"),
    (dict(soc_low=0.7, soc_high=0.6), "ecms.soc_low"),
    (dict(lambda0_source="magic"), "ecms.lambda0_source"),
    (dict(lambda0_source="value"), "ecms.lambda0_g_per_soc"),
    (dict(kinetic_fraction=1.5), "ecms.kinetic_fraction"),
])
def test_bad_values_are_one_line_errors(bad, needle):
    with pytest.raises(HevError, match=needle):
        check_ecms_config(EcmsConfig(**bad))


# (4) the CLI contract (`hev simulate controller=ecms` in a process): tests/integration/test_ecms_cli.py
