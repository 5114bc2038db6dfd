"""Evaluation figures by hand: fuel economy, both SoC corrections, % of DP, the correction curve."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hevems_cli import metrics
from hevems_cli.configs.common import VehicleConfig
from hevems_cli.dp.soc_correction import DPReference, FuelSocCurve, vehicle_g_per_soc
from hevems_cli.errors import HevError
from hevems_cli.evaluation.baselines import TimedPolicy
from hevems_cli.evaluation.scoring import add_pct_of_dp, curve_points, score
from hevems_cli.model.api import TRAJECTORY_COLUMNS

RHO = 0.74


def constructed(n: int = 100, fuel_per_step_g: float = 0.5, soc0: float = 0.6, soc_end: float = 0.6,
                engine_w: float = 10_000.0) -> pd.DataFrame:
    """n one-second steps at 10 m/s (1 km per 100 steps), constant fuel, SoC linear to soc_end."""
    df = pd.DataFrame(0.0, index=range(n), columns=TRAJECTORY_COLUMNS)
    df["time_s"] = np.arange(n, dtype=float)
    df["speed_mps"] = 10.0
    df["fuel_g"] = fuel_per_step_g
    df["fuel_rate_gps"] = fuel_per_step_g
    df["p_engine_w"] = engine_w
    soc = np.linspace(soc0, soc_end, n + 1)
    df["soc"] = soc[:-1]
    df["soc_next"] = soc[1:]
    df["cost"] = df["fuel_g"]
    df["feasible"] = True
    return df


def reference(soc0, s, f, g_per_soc=456.0) -> DPReference:
    """DP's reference of a curve whose point at SoC_0 is DP's own (charge-sustaining) solution."""
    curve = FuelSocCurve.from_points(s, f)
    return DPReference("x", curve.fuel_at(soc0), soc0, soc0, g_per_soc, curve, dp_raw_fuel_g=curve.fuel_at(soc0))


def linear_curve(soc0=0.6, slope=373.0, f0=300.0):
    s = np.array([0.55, 0.57, 0.59, 0.6, 0.61, 0.63])
    return reference(soc0, s, f0 + slope * (s - soc0))


def test_fuel_economy_by_hand_on_a_constructed_trajectory():
    df = constructed(n=200, fuel_per_step_g=0.37)  # 74 g over 2 km
    m = score(df, distance_m=2000.0, fuel_density_kgpl=RHO, ref=linear_curve(), kind="rule")
    assert m["fuel_g"] == pytest.approx(74.0)
    # 74 g / 740 g/L = 0.1 L over 2 km -> 5 L/100 km -> 235.215/5 mpg
    assert m["fuel_l_per_100km"] == pytest.approx(5.0)
    assert m["mpg"] == pytest.approx(47.043)
    assert m["distance_km"] == pytest.approx(2.0)
    # engine at 10 kW for 200 s = 0.5556 kWh for 74 g -> 133.2 g/kWh
    assert m["engine_bsfc_mean_gpkwh"] == pytest.approx(74.0 / (10.0 * 200 / 3600.0))
    assert m["engine_on_fraction"] == 1.0


def test_equivalence_factor_by_hand():
    # 8.1 Ah * 3600 s/h * 200 V = 5.832 MJ per unit SoC; at 30 % and 42.6 kJ/g: 456.3 g
    assert vehicle_g_per_soc(VehicleConfig(), 0.30) == pytest.approx(5.832e6 / (0.3 * 42600.0))
    assert vehicle_g_per_soc(VehicleConfig(), 0.30) == pytest.approx(456.34, abs=0.01)


def test_a_policy_ending_at_soc0_gets_no_correction():
    corr = linear_curve()
    df = constructed(soc_end=0.6)
    m = score(df, 1000.0, RHO, corr, kind="policy")
    assert m["soc_final"] == pytest.approx(0.6)
    assert m["fuel_corrected_g"] == pytest.approx(m["fuel_g"], abs=1e-9)
    assert m["fuel_corrected_equiv_g"] == pytest.approx(m["fuel_g"], abs=1e-9)


def test_a_controller_that_ends_lower_is_charged_for_it():
    corr = linear_curve(slope=373.0)
    low = score(constructed(soc_end=0.58), 1000.0, RHO, corr, kind="policy")
    # 0.02 SoC short: 373 g/SoC on DP's curve, 456 g/SoC at the constant factor
    assert low["fuel_corrected_g"] == pytest.approx(low["fuel_g"] + 0.02 * 373.0)
    assert low["fuel_corrected_equiv_g"] == pytest.approx(low["fuel_g"] + 0.02 * 456.0)
    high = score(constructed(soc_end=0.62), 1000.0, RHO, corr, kind="policy")
    assert high["fuel_corrected_g"] == pytest.approx(high["fuel_g"] - 0.02 * 373.0)
    # outside the curve the correction extrapolates the end segment's slope, and says so
    far = score(constructed(soc_end=0.50), 1000.0, RHO, corr, kind="policy")
    assert far["fuel_corrected_g"] == pytest.approx(far["fuel_g"] + 0.10 * 373.0)
    assert far["soc_outside_curve"] and not low["soc_outside_curve"]


def test_points_on_dp_curve_all_correct_to_f_of_soc0():
    """DP's own trajectories (points of its curve) correct exactly to F(SoC_0); the one ending at
    SoC_0 gets a correction of zero. Holds for a curved (convex) F too."""
    s = np.array([0.56, 0.58, 0.6, 0.62, 0.64])
    f = 300.0 + 380.0 * (s - 0.6) + 2000.0 * (s - 0.6) ** 2
    ref = reference(0.6, s, f)
    for si, fi in zip(s, f, strict=True):
        assert ref.corrected_dp(fi, si) == pytest.approx(300.0, abs=1e-9)
        assert ref.gap_pct(fi, si) == pytest.approx(0.0, abs=1e-12)
    assert ref.corrected_dp(300.0, 0.6) - 300.0 == 0.0
    assert ref.curve.fuel_at(0.59) == pytest.approx((f[1] + f[2]) / 2)
    # slope at SoC_0: the central difference of the two neighbouring points
    assert ref.g_per_soc_dp() == pytest.approx((f[3] - f[1]) / 0.04)
    # ... across the nearest solved point (a pinned solution ends anywhere in its band), one-sided at an end
    assert ref.curve.slope_at(0.6004) == ref.g_per_soc_dp()
    assert ref.curve.slope_at(0.56) == pytest.approx((f[1] - f[0]) / 0.02)


def test_an_episode_from_another_start_is_corrected_to_its_own_start():
    ref = linear_curve(slope=373.0)
    assert ref.corrected(100.0, 0.57, 0.59) == pytest.approx(100.0 + 0.02 * 373.0)
    assert ref.corrected_equivalence(100.0, 0.57, 0.59) == pytest.approx(100.0 + 0.02 * 456.0)
    # without a curve, the reference corrects by the constant factor, and trusts only +-span
    eq = DPReference("x", 300.0, 0.6, 0.6, 456.0)
    assert eq.method == "equivalence" and eq.g_per_soc_dp() == 456.0
    assert eq.corrected(100.0, 0.58) == pytest.approx(100.0 + 0.02 * 456.0)
    assert eq.soc_in_range(0.65, span=0.05) and not eq.soc_in_range(0.66, span=0.05)
    with pytest.raises(HevError, match="no DP fuel-final-SoC curve"):
        eq.corrected_dp(100.0, 0.58)


def test_curve_drops_infeasible_points_and_needs_two():
    curve = FuelSocCurve.from_points(np.array([0.62, 0.58, 0.6]), np.array([310.0, np.nan, 300.0]))
    assert list(curve.soc_final) == [0.6, 0.62]
    with pytest.raises(HevError, match="fewer than two"):
        FuelSocCurve.from_points(np.array([0.6, 0.62]), np.array([300.0, np.inf]))


def test_pct_of_dp_is_the_ratio_of_corrected_fuels():
    methods = {
        "dp": {"fuel_corrected_g": 200.0, "fuel_corrected_equiv_g": 210.0},
        "rule": {"fuel_corrected_g": 210.0, "fuel_corrected_equiv_g": 210.0},
        "ddpg": {"fuel_corrected_g": 250.0, "fuel_corrected_equiv_g": 262.5},
    }
    add_pct_of_dp(methods)
    assert methods["dp"]["pct_of_dp"] == pytest.approx(100.0)
    assert methods["rule"]["pct_of_dp"] == pytest.approx(100.0 * 200 / 210)  # 95.24
    assert methods["ddpg"]["pct_of_dp"] == pytest.approx(80.0)
    assert methods["ddpg"]["pct_of_dp_equiv"] == pytest.approx(80.0)
    assert methods["rule"]["pct_of_dp_equiv"] == pytest.approx(100.0)


def test_curve_points_pin_soc0_and_span_every_final_soc():
    pts = curve_points(0.6, [0.57, 0.605, None], spacing=0.01, min_points=5, margin=0.01,
                       soc_min=0.2, soc_max=0.9)
    assert 0.6 in pts
    assert pts.min() <= 0.56 + 1e-12 and pts.max() >= 0.615 - 1e-12
    assert np.all(np.diff(pts) <= 0.01 + 1e-9)
    assert len(curve_points(0.6, [0.6], 0.01, 7, 0.0, 0.2, 0.9)) >= 7
    # a wide span gets a coarser spacing instead of more than max_points DP solves
    wide = curve_points(0.6, [0.25], 0.01, 5, 0.01, 0.2, 0.9, max_points=25)
    assert len(wide) <= 26 and wide.min() <= 0.24 + 1e-9 and 0.6 in wide
    # never outside the SoC window
    assert curve_points(0.6, [0.21], 0.01, 5, 0.05, 0.2, 0.9).min() >= 0.2


def test_timed_policy_records_each_call():
    calls = []

    def pol(k, soc):
        calls.append((k, soc))
        return 1000.0 * k

    tp = TimedPolicy(pol)
    assert [tp(k, 0.6) for k in range(5)] == [0.0, 1000.0, 2000.0, 3000.0, 4000.0]
    assert len(tp.ns) == 5 and len(calls) == 5
    assert tp.mean_us() == pytest.approx(np.mean(tp.ns) / 1000.0)
    assert TimedPolicy(pol).mean_us() is None


def test_fuel_units_by_hand():
    # 740 g of 0.74 kg/L petrol is one litre; 74 g over 2 km is 0.1 L / 2 km = 5 L/100 km
    assert metrics.fuel_g_to_l(740.0, 0.74) == pytest.approx(1.0)
    assert metrics.fuel_l_to_g(metrics.fuel_g_to_l(123.4, 0.74), 0.74) == pytest.approx(123.4)
    assert metrics.l_per_100km(74.0, 2.0, 0.74) == pytest.approx(5.0)
    # US MPG: 100 km = 62.137 mi, 5 L = 1.3209 gal -> 47.04 mpg
    assert metrics.mpg(5.0) == pytest.approx((100.0 / 1.609344) / (5.0 / 3.785411784), rel=1e-5)
    assert metrics.mpg(0.0) == float("inf") and np.isnan(metrics.l_per_100km(1.0, 0.0, 0.74))
