"""The ADVISOR first-generation Prius (THS-I) vehicle against its raw tables, by hand (SPEC §2)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from hevems_cli.cli import app
from hevems_cli.configs import compose_typed
from hevems_cli.configs.common import VehicleConfig
from hevems_cli.configs.simulate import RuleControllerConfig
from hevems_cli.controllers.rule import rule_policy
from hevems_cli.cycles import Cycle
from hevems_cli.dp.soc_correction import equivalence_g_per_soc
from hevems_cli.errors import InputError
from hevems_cli.model import api, powertrain
from hevems_cli.model.build import build_powertrain
from hevems_cli.paths import DATA_DIR

MAPS = DATA_DIR / "maps/prius_jpn_advisor"
RPM = 2 * math.pi / 60
LBFT = 1.356  # lbft2Nm in FC_PRIUS_JPN.m


def _csv(name: str) -> pd.DataFrame:
    """A raw table of the map folder, read here independently of hevems_cli.model.advisor_maps."""
    lines = (MAPS / name).read_text().splitlines()
    start = next(i for i, ln in enumerate(lines) if not ln.lstrip('"').startswith("#"))
    return pd.read_csv(MAPS / name, skiprows=start)


def _raw_fuel():
    df = _csv("FC_PRIUS_JPN_fuel_map_gps.csv")
    return df.iloc[:, 0].to_numpy(float), np.array([float(c) for c in df.columns[1:]]), df.iloc[:, 1:].to_numpy(float)


def _vehicle_fields() -> dict:
    """`vehicle=prius_jpn_advisor` as composed: its YAML on top of the schema's defaults (the values
    it shares with the THS-II defaults are not restated there)."""
    return dataclasses.asdict(compose_typed("simulate", ["vehicle=prius_jpn_advisor"]).vehicle)


@pytest.fixture(scope="module")
def cfg():
    return VehicleConfig(**_vehicle_fields())


@pytest.fixture(scope="module")
def pt(cfg):
    return build_powertrain(cfg)


def _node(x0, dx, x):
    """Index of x on a uniform axis, asserting it is a node."""
    k = (x - x0) / dx
    assert abs(k - round(k)) < 1e-6, (x, x0, dx)
    return int(round(k))


# ---------------------------------------------------------------- engine


@pytest.mark.parametrize(
    "rpm, lbft, fuel_gps, bsfc_hand",
    [
        # 2000 rpm = 209.4395 rad/s, 37.6 lb-ft = 50.9856 N*m: P = 10678.4 W; 0.7466 g/s * 3.6e6 / P
        (2000, 37.6, 0.7466, 251.701),
        (1000, 6.3, 0.1513, 608.853),  # 104.7198 rad/s x 8.5428 N*m = 894.6 W
        (3000, 56.4, 1.5497, 232.200),  # 314.1593 x 76.4784 = 24026.4 W
        (4000, 75.2, 2.7501, 231.785),  # 418.8790 x 101.9712 = 42713.6 W (the rated point)
        (2500, 62.7, 1.3998, 226.398),  # 261.7994 x 85.0212 = 22258.5 W
    ],
)
def test_bsfc_at_map_nodes_is_fuel_over_power_by_hand(pt, rpm, lbft, fuel_gps, bsfc_hand):
    _, _, raw = _raw_fuel()
    w, t = rpm * RPM, lbft * LBFT
    i = _node(pt.bsfc_w0, pt.bsfc_dw, w)
    j = _node(pt.bsfc_t0, pt.bsfc_dt, t)
    assert fuel_gps in raw  # the value is the file's
    assert pt.bsfc_gpkwh[i, j] == pytest.approx(fuel_gps * 3.6e6 / (w * t), rel=1e-9)
    assert pt.bsfc_gpkwh[i, j] == pytest.approx(bsfc_hand, abs=1e-3)
    assert powertrain.engine_fuel_rate(pt, w, t) == pytest.approx(fuel_gps, rel=1e-9)


def _bilinear_by_hand(xa, ya, z, x, y):
    i = min(max(int(np.searchsorted(xa, x, side="right")) - 1, 0), len(xa) - 2)
    j = min(max(int(np.searchsorted(ya, y, side="right")) - 1, 0), len(ya) - 2)
    u = (x - xa[i]) / (xa[i + 1] - xa[i])
    v = (y - ya[j]) / (ya[j + 1] - ya[j])
    return (1 - u) * (1 - v) * z[i, j] + u * (1 - v) * z[i + 1, j] + (1 - u) * v * z[i, j + 1] + u * v * z[i + 1, j + 1]


def test_grid_nodes_reproduce_advisors_bilinear_fuel_rate(pt):
    """Where no row has levelled off yet, every loaded grid node's BSFC x power equals ADVISOR's
    bilinear interpolation of the raw g/s table over rpm x lb-ft."""
    n, lbft, raw = _raw_fuel()
    # the last column before which every row still rises (first occurrence of a row's maximum)
    j_last = min(int(np.argmax(row)) for row in raw)
    nw, nt = pt.bsfc_gpkwh.shape
    w = pt.bsfc_w0 + pt.bsfc_dw * np.arange(nw)
    t = pt.bsfc_t0 + pt.bsfc_dt * np.arange(nt)
    inside = (t >= lbft[0] * LBFT - 1e-9) & (t <= lbft[j_last] * LBFT + 1e-9)
    assert inside.sum() > 100
    worst = 0.0
    for a in range(nw):
        for b in np.flatnonzero(inside):
            ours = pt.bsfc_gpkwh[a, b] * w[a] * t[b] / 3.6e6
            ref = _bilinear_by_hand(n, lbft, raw, w[a] / RPM, t[b] / LBFT)
            worst = max(worst, abs(ours - ref) / ref)
    assert worst < 1e-9


def test_min_bsfc_matches_the_files_statement_and_advisors_raw_table_undercuts_it(pt):
    """FC_PRIUS_JPN.m says 'Min bsfc = 224'. Its rows rise linearly in torque until they level off
    2-3 lb-ft below fc_max_trq; read as is, the band below the max-torque curve gets torque for
    free (docs/vehicles.md). With the levelled cells rebuilt on each row's line, the minimum within
    the max-torque curve is within 1 % of the stated 224 g/kWh."""
    from hevems_cli.model import advisor_maps

    def min_within_tmax(bsfc, w, t):
        tmax = np.array([powertrain.engine_torque_max(pt, x) for x in w])
        ok = (t[None, :] > 0) & (t[None, :] <= tmax[:, None] + 1e-9)
        return np.where(ok, bsfc, np.inf).min()

    nw, nt = pt.bsfc_gpkwh.shape
    w = pt.bsfc_w0 + pt.bsfc_dw * np.arange(nw)
    t = pt.bsfc_t0 + pt.bsfc_dt * np.arange(nt)
    ours = min_within_tmax(pt.bsfc_gpkwh, w, t)
    _, _, raw_bsfc = advisor_maps.engine_bsfc(MAPS, reconstruct_clipped=False)
    as_is = min_within_tmax(raw_bsfc, w, t)
    print(f"min BSFC within T_max: {ours:.1f} g/kWh (ADVISOR's table as is: {as_is:.1f})")
    assert ours == pytest.approx(224.0, rel=0.01)
    assert as_is < 224.0 * 0.99


def test_engine_max_torque_is_the_table_in_newton_metres(pt):
    df = _csv("FC_PRIUS_JPN_max_torque.csv")
    for rpm, lbft in zip(df["speed_rpm"], df["max_torque_lbft"], strict=True):
        assert powertrain.engine_torque_max(pt, rpm * RPM) == pytest.approx(lbft * LBFT, rel=1e-9)
    # between the 3500 and 4000 rpm nodes: linear, as ADVISOR interpolates
    assert powertrain.engine_torque_max(pt, 3750 * RPM) == pytest.approx((73.7 + 75.2) / 2 * LBFT, rel=1e-9)
    # the largest power on the curve bounds the action space
    assert pt.pe_max_w <= 75.2 * LBFT * 4000 * RPM


# ---------------------------------------------------------------- machines and battery


def test_raw_efficiency_maps_are_mirror_symmetric():
    """The model has one |speed| x |torque| map per machine; ADVISOR's signed maps must mirror."""
    for name, signed_speed in (("MC_PRIUS_JPN_eff_map.csv", False), ("GC_PRIUS_JPN_eff_map.csv", True)):
        df = _csv(name)
        z = df.iloc[:, 1:].to_numpy(float)
        cols = np.array([float(c) for c in df.columns[1:]])
        assert np.array_equal(cols, -cols[::-1]) and np.array_equal(z, z[:, ::-1])
        if signed_speed:
            rows = df.iloc[:, 0].to_numpy(float)
            assert np.array_equal(rows, -rows[::-1]) and np.array_equal(z, z[::-1])


@pytest.mark.parametrize(
    "machine, rpm, nm, raw",
    [
        ("mg2", 3000, 65, 0.96), ("mg2", 500, 305, 0.56), ("mg2", 6000, 5, 0.79), ("mg2", 1500, 185, 0.86),
        ("mg1", 2500, 25, 0.89), ("mg1", 5500, 55, 0.88), ("mg1", 1000, 5, 0.81), ("mg1", 4000, 45, 0.89),
    ],
)
def test_machine_efficiency_is_the_raw_value_times_0_95(pt, machine, rpm, nm, raw):
    w = rpm * RPM
    p_mech = nm * w
    elec = (powertrain.mg2_electric if machine == "mg2" else powertrain.mg1_electric)(pt, w, float(nm))
    assert p_mech / elec == pytest.approx(0.95 * raw, rel=1e-9)  # motoring: P_el = P / eta
    gen = (powertrain.mg2_electric if machine == "mg2" else powertrain.mg1_electric)(pt, -w, float(nm))
    assert gen / -p_mech == pytest.approx(0.95 * raw, rel=1e-9)  # generating: P_el = P * eta


def test_machine_torque_limits_are_the_tables(pt):
    mc = _csv("MC_PRIUS_JPN_max_torque.csv")
    for rpm, nm in zip(mc["speed_rpm"], mc["max_torque_Nm"], strict=True):
        assert powertrain.mg2_torque_max(pt, rpm * RPM) == pytest.approx(nm, rel=1e-9)
    # 4230 -> 6000 rpm: linear between 67.8 and 47.7 N*m, as ADVISOR interpolates
    assert powertrain.mg2_torque_max(pt, 5000 * RPM) == pytest.approx(67.8 + (47.7 - 67.8) * (5000 - 4230) / 1770)
    gc = _csv("GC_PRIUS_JPN_max_torque.csv")
    for rpm, nm in zip(gc["speed_rpm"], gc["max_torque_Nm"], strict=True):
        assert powertrain.mg1_torque_max(pt, rpm * RPM) == pytest.approx(nm, rel=1e-9)  # |speed|: both signs
    assert pt.mg1_w_max_radps == pytest.approx(5500 * RPM)
    assert pt.mg2_w_max_radps == pytest.approx(mc["speed_rpm"].max() * RPM)


@pytest.mark.parametrize("pb_w, soc", [(10000.0, 0.6), (-8000.0, 0.6), (5000.0, 0.25), (-12000.0, 0.85)])
def test_battery_is_40_modules_in_series_with_6_ah(pt, pb_w, soc):
    b = _csv("ESS_NIMH6_module_Voc_R_vs_SoC.csv")
    s = b["SoC"].to_numpy()
    voc = 40 * np.interp(soc, s, b["Voc_V_module"])
    r = 40 * np.interp(soc, s, b["R_dis_ohm_module"] if pb_w > 0 else b["R_chg_ohm_module"])
    i = (voc - math.sqrt(voc**2 - 4 * r * pb_w)) / (2 * r)
    assert powertrain.soc_rate(pt, pb_w, soc) == pytest.approx(-i / (6.0 * 3600), rel=1e-9)


def test_vehicle_scalars_are_the_advisor_files():
    sc = pd.read_csv(MAPS / "vehicle_driveline_scalars.csv").set_index("parameter")["value"]
    y = _vehicle_fields()
    pairs = {
        "mass_kg": "veh_mass (saved vehicle override)", "drag_coeff": "veh_CD", "frontal_area_m2": "veh_FA",
        "air_density_kgpm3": "veh_air_density", "gravity_mps2": "veh_gravity", "wheel_radius_m": "wh_radius",
        "rolling_coeff": "wh_1st_rrc", "ring_teeth": "tx_pg_r", "sun_teeth": "tx_pg_s",
        "final_drive_ratio": "fd_ratio", "accessory_power_w": "acc_elec_pwr", "fuel_lhv_jpg": "fc_fuel_lhv",
    }
    for key, param in pairs.items():
        assert float(y[key]) == pytest.approx(float(sc[param])), key
    assert y["fuel_density_kgpl"] == pytest.approx(float(sc["fc_fuel_den"]) / 1000)
    assert float(sc["wh_2nd_rrc"]) == 0.0  # no speed-dependent rolling term to model
    assert y["map_format"] == "advisor" and y["battery_model"] == "table"


def test_unknown_map_format_is_an_input_error():
    with pytest.raises(InputError, match="map_format"):
        build_powertrain(VehicleConfig(**{**_vehicle_fields(), "map_format": "fastsim"}))


# ---------------------------------------------------------------- operating line


def test_computed_line_is_never_worse_than_advisors_operating_line(pt, cfg):
    """ADVISOR's PTC line (cs_fc_pwr_opt, cs_fc_spd_opt) is only a cross-check. Our line minimises
    fuel over a speed grid of engine_line_speed_step_rpm, so it may lose to a reference speed
    between grid points by at most what moving that speed to its neighbouring grid speed costs."""
    ref = _csv("PTC_PRIUS_JPN_engine_operating_line.csv")
    step = cfg.engine_line_speed_step_rpm
    diffs = []
    for p_w, rpm in zip(ref["eng_power_W"].astype(float), ref["eng_speed_rpm"].astype(float), strict=True):
        w_ref = rpm * RPM
        if not (cfg.engine_speed_min_rpm <= rpm <= cfg.engine_speed_max_rpm) or p_w > pt.pe_max_w:
            continue
        if p_w / w_ref > powertrain.engine_torque_max(pt, w_ref):
            continue  # not feasible on this model
        fuel_ref = powertrain.engine_fuel_rate(pt, w_ref, p_w / w_ref)
        slack = math.inf
        for g in (math.floor(rpm / step) * step, math.ceil(rpm / step) * step):
            wg = g * RPM
            if p_w / wg <= powertrain.engine_torque_max(pt, wg):
                slack = min(slack, max(0.0, powertrain.engine_fuel_rate(pt, wg, p_w / wg) - fuel_ref))
        we, _, fuel = powertrain.engine_operating_point(pt, p_w)
        diffs.append((p_w, abs(we / RPM - rpm)))
        assert fuel <= fuel_ref + slack + 1e-12, (p_w, fuel, fuel_ref)
    biggest = max(diffs, key=lambda d: d[1])
    print(f"largest speed difference to ADVISOR's line: {biggest[1]:.0f} rpm at {biggest[0]:.0f} W "
          f"over {len(diffs)} points")
    assert len(diffs) == len(ref)  # every ADVISOR point is feasible here


# ---------------------------------------------------------------- power split and the CLI


def _split(pt, v0, v1, pe_w):
    out = powertrain.new_split_buffer()
    vbar, _, force, pd_ = powertrain.wheel_demand(pt, v0, v1, 1.0)
    powertrain.power_split(pt, vbar, force, pd_, pe_w, out)
    return pd_, out


@pytest.mark.parametrize("v0, v1, pe_w", [(12.0, 13.0, 15000.0), (20.0, 20.0, 8000.0), (15.0, 15.3, 0.0),
                                          (8.0, 8.5, 12000.0), (25.0, 25.5, 30000.0)])
def test_energy_balance_of_a_step(pt, v0, v1, pe_w):
    pd_, out = _split(pt, v0, v1, pe_w)
    assert out[powertrain.OK] == 1.0
    fuel_power_w = out[powertrain.FUEL_GPS] * pt.fuel_lhv_jpg
    eta_engine = pe_w / fuel_power_w if fuel_power_w > 0 else 0.0
    p_mech_machines = out[powertrain.T_MG1] * out[powertrain.W_MG1] + out[powertrain.T_MG2] * out[powertrain.W_MG2]
    losses = (out[powertrain.P_MG1_EL] + out[powertrain.P_MG2_EL]) - p_mech_machines
    assert losses >= -1e-9
    # fuel power * eta + battery power = wheel power + machine losses + the 700 W accessory load
    assert fuel_power_w * eta_engine + out[powertrain.PB] == pytest.approx(pd_ + losses + 700.0, rel=1e-9, abs=1e-6)
    if pe_w > 0:
        assert 0.2 < eta_engine < 0.41  # a gasoline engine on its best line


def test_simulate_udds_runs_and_is_plausible(tmp_path, monkeypatch):
    """Plausibility, not tuning: the same 2.5-6 L/100 km window as the THS-II baseline, and after an
    equivalence SoC correction no better than the THS-II default (an older, smaller-battery THS-I)."""
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["simulate", "vehicle=prius_jpn_advisor", "cycle=udds", "tracking.enabled=false",
                                   f"hydra.run.dir={tmp_path}/run"])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "run/summary.json").read_text())
    assert s["distance_km"] == pytest.approx(11.99, abs=0.01)
    assert s["trace_misses"] == 0 and s["infeasible_steps"] == 0
    assert s["fuel_l_per_100km"] == pytest.approx(s["fuel_g"] / 749.0 / s["distance_km"] * 100)
    assert 2.5 <= s["fuel_l_per_100km"] <= 6.0
    assert 0.2 <= s["soc_final"] <= 0.9

    # the THS-II default with the same rule controller, both corrected to SoC_0 = 0.6
    ref_cfg = VehicleConfig()
    ref_pt = build_powertrain(ref_cfg)
    steps = api.prepare_steps(ref_pt, Cycle.standard("udds"))
    tr = api.rollout(ref_pt, steps, rule_policy(RuleControllerConfig(), steps, ref_pt.pe_max_w), 0.6, 0.6, 500.0)
    ref = api.trajectory_figures(tr, steps.distance_m, ref_cfg.fuel_density_kgpl)
    adv_cfg = VehicleConfig(**_vehicle_fields())
    g_adv = equivalence_g_per_soc(adv_cfg.battery_capacity_ah, adv_cfg.battery_voc_v, adv_cfg.fuel_lhv_jpg)
    g_ref = equivalence_g_per_soc(ref_cfg.battery_capacity_ah, ref_cfg.battery_voc_v, ref_cfg.fuel_lhv_jpg)
    adv_l = (s["fuel_g"] + (0.6 - s["soc_final"]) * g_adv) / 749.0 / s["distance_km"] * 100
    ref_l = (ref["fuel_g"] + (0.6 - ref["soc_final"]) * g_ref) / 740.0 / ref["distance_km"] * 100
    print(f"UDDS ADVISOR THS-I: {s['fuel_g']:.1f} g, {s['fuel_l_per_100km']:.3f} L/100 km, SoC -> "
          f"{s['soc_final']:.4f}; SoC-corrected {adv_l:.3f} vs THS-II {ref_l:.3f} L/100 km")
    assert adv_l >= ref_l
