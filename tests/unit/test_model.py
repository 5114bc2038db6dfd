"""The powertrain model against hand calculations, closed forms and invariants (SPEC §2)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from hevems_cli.configs.common import VehicleConfig
from hevems_cli.cycles import Cycle
from hevems_cli.errors import InfeasibleCycleError
from hevems_cli.model import api, powertrain
from hevems_cli.model.build import RPM, bilinear, build_powertrain
from hevems_cli.paths import CONF_DIR, DATA_DIR


@pytest.mark.parametrize(
    "v0, v1",
    [(0.0, 0.0), (10.0, 10.0), (10.0, 12.0), (20.0, 18.0), (0.0, 1.5), (30.0, 30.5)],
)
def test_power_demand_matches_hand_calculation(pt, v0, v1):
    vbar, acc, force, pd_ = powertrain.wheel_demand(pt, v0, v1, 1.0)
    # seed Eq. 1-4 written out with Table 1's numbers
    v = (v0 + v1) / 2
    a = v1 - v0
    roll = 0.012 * 1325 * 9.8 * v if v > 0 else 0.0
    aero = 0.5 * 1.225 * 2.16 * 0.26 * v**3
    inertia = 1325 * a * v
    assert vbar == pytest.approx(v)
    assert acc == pytest.approx(a)
    assert pd_ == pytest.approx(roll + aero + inertia, rel=1e-12, abs=1e-9)


def test_pd_at_constant_50_kmh_by_hand(pt):
    # 50 km/h = 13.889 m/s: roll 0.012*1325*9.8 = 155.82 N; aero 0.5*1.225*2.16*0.26*13.889^2
    # = 0.34398*192.90 = 66.354 N; P_d = 222.174 N * 13.889 m/s = 3085.75 W
    v = 50 / 3.6
    _, _, force, pd_ = powertrain.wheel_demand(pt, v, v, 1.0)
    assert force == pytest.approx(155.82 + 66.354, abs=0.01)
    assert pd_ == pytest.approx(3085.75, abs=0.2)


@pytest.mark.parametrize("pb_w", [-21000.0, -5000.0, 0.0, 1000.0, 12000.0, 25000.0])
def test_battery_eq8_closed_form(pt, pb_w):
    voc, r, q = 200.0, 0.25, 8.1 * 3600
    current = (voc - math.sqrt(voc**2 - 4 * r * pb_w)) / (2 * r)
    # the current solves P_b = (V_oc - I r) I
    assert (voc - current * r) * current == pytest.approx(pb_w, abs=1e-6)
    assert powertrain.soc_rate(pt, pb_w, 0.6) == pytest.approx(-current / q, rel=1e-12, abs=1e-15)


def test_battery_cannot_deliver_beyond_voc_squared_over_4r(pt):
    assert math.isnan(powertrain.soc_rate(pt, 200.0**2 / (4 * 0.25) + 1.0, 0.6))


def _split(pt, v0, v1, pe_w):
    out = powertrain.new_split_buffer()
    vbar, _, force, pd_ = powertrain.wheel_demand(pt, v0, v1, 1.0)
    powertrain.power_split(pt, vbar, force, pd_, pe_w, out)
    return vbar, force, pd_, out


@pytest.mark.parametrize("v0, v1, pe_w", [(12.0, 13.0, 15000.0), (20.0, 20.0, 8000.0), (5.0, 6.0, 30000.0)])
def test_planetary_speed_and_torque_relations(pt, v0, v1, pe_w):
    vbar, force, pd_, out = _split(pt, v0, v1, pe_w)
    R, S, Kfd, rw = 78.0, 30.0, 3.93, 0.287
    w_ring = Kfd * vbar / rw
    # Willis equation of the planetary set: (R + S) w_carrier = R w_ring + S w_sun
    assert (R + S) * out[powertrain.WE] == pytest.approx(R * w_ring + S * out[powertrain.W_MG1], rel=1e-12)
    assert out[powertrain.W_MG2] == pytest.approx(w_ring)
    assert out[powertrain.T_MG1] == pytest.approx(-S / (R + S) * out[powertrain.TE])
    assert out[powertrain.T_MG2] == pytest.approx(force * rw / Kfd - R / (R + S) * out[powertrain.TE])
    assert out[powertrain.WE] * out[powertrain.TE] == pytest.approx(pe_w, rel=1e-9)


@pytest.mark.parametrize("v0, v1, pe_w", [(12.0, 13.0, 15000.0), (20.0, 20.0, 8000.0), (15.0, 15.3, 0.0),
                                          (8.0, 8.5, 20000.0)])
def test_energy_balance_of_a_step(pt, v0, v1, pe_w):
    _, _, pd_, out = _split(pt, v0, v1, pe_w)
    assert out[powertrain.OK] == 1.0
    fuel_power_w = out[powertrain.FUEL_GPS] * pt.fuel_lhv_jpg
    eta_engine = pe_w / fuel_power_w if fuel_power_w > 0 else 0.0
    p_mech_machines = out[powertrain.T_MG1] * out[powertrain.W_MG1] + out[powertrain.T_MG2] * out[powertrain.W_MG2]
    losses = (out[powertrain.P_MG1_EL] + out[powertrain.P_MG2_EL]) - p_mech_machines
    assert losses >= -1e-9  # machines only ever lose energy
    # fuel power * eta + battery power covers the wheel power plus the machine losses
    assert fuel_power_w * eta_engine + out[powertrain.PB] == pytest.approx(pd_ + losses, rel=1e-9, abs=1e-6)
    if pe_w > 0:
        assert 0.2 < eta_engine < 0.41  # a gasoline engine on its best line


def test_braking_regenerates_within_limits_and_friction_takes_the_rest(pt):
    _, _, pd_, out = _split(pt, 25.0, 22.0, 30000.0)
    assert pd_ < 0
    assert out[powertrain.OK] == 1.0 and out[powertrain.PE] == 0.0 and out[powertrain.FUEL_GPS] == 0.0
    assert out[powertrain.PB] >= -pt.pb_chg_max_w - 1e-6
    assert out[powertrain.P_BRAKE] <= 0.0
    # wheel energy = regenerated mechanical energy + friction
    assert out[powertrain.T_MG2] * out[powertrain.W_MG2] + out[powertrain.P_BRAKE] == pytest.approx(pd_)


def test_regen_is_cut_at_full_battery(pt):
    nxt, ok = powertrain.battery_step(pt, -20000.0, pt.soc_max - 1e-5, 1.0, True)
    assert ok and nxt == pytest.approx(pt.soc_max)
    _, ok = powertrain.battery_step(pt, -20000.0, pt.soc_max - 1e-5, 1.0, False)
    assert not ok  # charging by the engine past the window is infeasible, not clamped


def test_soc_floor_is_feasibility_not_a_clamp(pt):
    nxt, ok = powertrain.battery_step(pt, 20000.0, pt.soc_min + 1e-5, 1.0, False)
    assert not ok and nxt < pt.soc_min


def test_optimal_line_is_never_worse_than_the_prius_datas_line(pt):
    """Our line minimises fuel on the map; the Prius data's own line is a cross-check."""
    ref = pd.read_csv(DATA_DIR / "maps/prius_thsii_lian/engine_optimal_operating_line.csv")
    diffs = []
    worse = []
    for p_w, w_ref in zip(ref["eng_power_W"], ref["eng_speed_rad_s"], strict=True):
        if p_w < 10000 or w_ref < pt.we_min_radps:
            continue  # the reference idles at 800 rpm below 10 kW, outside our 1000 rpm floor
        we, te, fuel = powertrain.engine_operating_point(pt, float(p_w))
        t_ref = p_w / w_ref
        if t_ref > powertrain.engine_torque_max(pt, w_ref):
            continue
        fuel_ref = powertrain.engine_fuel_rate(pt, w_ref, t_ref)
        diffs.append(abs(we - w_ref) / RPM)
        if fuel > fuel_ref * (1 + 2e-3):  # 0.2 %: interpolation between 50 W line points
            worse.append((p_w, fuel, fuel_ref))
    print(f"largest speed difference to the Prius data's line: {max(diffs):.0f} rpm over {len(diffs)} points")
    assert len(diffs) >= 20
    assert not worse


def test_line_brute_force_at_one_power(pt):
    """At 20 kW, scan every rpm on a fine grid: the line's fuel rate is the minimum."""
    p = 20000.0
    w = np.arange(1000, 4500.1, 1.0) * RPM
    t = p / w
    ok = t <= np.array([powertrain.engine_torque_max(pt, x) for x in w])
    axis_w = pt.bsfc_w0 + pt.bsfc_dw * np.arange(pt.bsfc_gpkwh.shape[0])
    axis_t = pt.bsfc_t0 + pt.bsfc_dt * np.arange(pt.bsfc_gpkwh.shape[1])
    fuel = bilinear(axis_w, axis_t, pt.bsfc_gpkwh, w, t) * p / 3.6e6
    _, _, line_fuel = powertrain.engine_operating_point(pt, p)
    assert line_fuel <= fuel[ok].min() * (1 + 1e-3)


@pytest.mark.parametrize("name", ["udds", "hwfet", "wltc_class3b", "nedc", "us06"])
def test_cycle_distance_and_duration_match_shipped_summary(name):
    import json

    ref = json.loads((DATA_DIR / "cycles/standard/summary.json").read_text())[name]
    cyc = Cycle.standard(name)
    assert cyc.duration_s == ref["dur"]
    assert cyc.distance_km == pytest.approx(ref["d_trap_km"], rel=1e-9)
    assert len(cyc.time_s) == ref["n"]


def test_udds_is_11_99_km_and_1369_s():
    cyc = Cycle.standard("udds")
    assert cyc.duration_s == 1369 and round(cyc.distance_km, 2) == 11.99


def test_us06_is_infeasible_with_a_clear_error_and_trace_miss_counts(pt):
    cyc = Cycle.standard("us06")
    with pytest.raises(InfeasibleCycleError) as e:
        api.prepare_steps(pt, cyc)
    msg = str(e.value)
    assert "us06" in msg and "deliverable" in msg and "trace_miss" in msg
    steps = api.prepare_steps(pt, cyc, trace_miss=True)
    assert steps.trace_misses == len(e.value.rows) > 0
    assert np.all(steps.p_demand_w <= steps.p_demand_requested_w + 1e-9)


def test_projection_returns_a_feasible_action(pt):
    steps = api.prepare_steps(pt, Cycle.standard("udds"))
    out = powertrain.new_split_buffer()
    rng = np.random.default_rng(0)
    for k in rng.integers(0, steps.n, 60):
        for soc in (0.21, 0.6, 0.89):
            req = rng.uniform(-5000, 70000)
            a = powertrain.project_action(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k], 1.0, req, soc,
                                 api.PROJECTION_GRID_W, out)
            if a < 0:
                continue
            ok, _, _ = powertrain.step_outcome(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k], 1.0, a,
                                      soc, out)
            assert ok


def test_step_table_agrees_with_step_outcome(pt):
    steps = api.prepare_steps(pt, Cycle.standard("nycc"))
    grid = np.arange(0, 57001, 3000.0)
    fuel, pb, ok, dsoc = api.step_table(pt, steps, grid)
    out = powertrain.new_split_buffer()
    for k in range(0, steps.n, 37):
        for j, pe in enumerate(grid):
            feas, nxt, f = powertrain.step_outcome(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k],
                                          steps.dt_s[k], pe, 0.6, out)
            assert f == pytest.approx(fuel[k, j])
            if ok[k, j] and steps.p_demand_w[k] > 0:
                assert nxt == pytest.approx(0.6 + dsoc[k, j])
                assert feas


def test_battery_table_variant_uses_soc_dependent_voc():
    cfg = VehicleConfig(name="prius_battery_table", battery_model="table")
    pt_t = build_powertrain(cfg)
    r_low, r_high = powertrain.soc_rate(pt_t, 10000.0, 0.25), powertrain.soc_rate(pt_t, 10000.0, 0.85)
    # higher V_oc at high SoC -> less current for the same power
    assert abs(r_high) < abs(r_low)
    voc, r = 224.2510986 * 0.5 + 222.360199 * 0.5, 0.363394618 * 0.5 + 0.357095093 * 0.5
    i = (voc - math.sqrt(voc**2 - 4 * r * 10000.0)) / (2 * r)
    assert powertrain.soc_rate(pt_t, 10000.0, 0.75) == pytest.approx(-i / (8.1 * 3600), rel=1e-9)


@pytest.mark.parametrize("vehicle", sorted(p.stem for p in (CONF_DIR / "vehicle").glob("*.yaml")))
def test_every_vehicle_hands_the_kernels_one_kind_of_array(vehicle):
    """numba compiles a kernel once per argument type, and a read-only array is another type
    than a writable one: each shipped vehicle's powertrain, and a cycle read from read-only
    buffers (Parquet, pandas' copy-on-write), must hand over C-contiguous writable float64
    arrays, or each kernel that takes them compiles a second time (seconds per stage)."""
    from hevems_cli.configs import compose_typed

    pt = build_powertrain(compose_typed("simulate", [f"vehicle={vehicle}"]).vehicle)
    arrays = {name: value for name, value in pt._asdict().items() if isinstance(value, np.ndarray)}
    assert arrays
    for name, a in arrays.items():
        assert a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable, (vehicle, name)


def test_a_cycle_from_read_only_buffers_holds_writable_arrays():
    frozen = np.array([0.0, 1.0, 2.0])
    frozen.setflags(write=False)
    strided = np.array([5.0, 0.0, 6.0, 0.0, 7.0])[::2]  # a view with a stride: not C-contiguous
    cyc = Cycle("frozen", frozen, strided)
    for a in (cyc.time_s, cyc.speed_mps):
        assert a.flags.writeable and a.flags.c_contiguous
    assert np.array_equal(cyc.time_s, frozen) and np.array_equal(cyc.speed_mps, strided)
    assert not frozen.flags.writeable  # the caller's array is left as it was
