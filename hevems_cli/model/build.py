"""Load a vehicle's component maps and build the `Powertrain` the numba kernels use.

The optimal operating line is computed here from the BSFC map (SPEC §2): for each engine power,
the speed in [n_min, n_max] with T <= T_max(w) that minimises the fuel rate. The Prius data's own
line (`engine_optimal_operating_line.csv`) is only a cross-check (tests compare the two).
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from hevems_cli.configs.common import BatteryModel, MapFormat, VehicleConfig
from hevems_cli.errors import InputError
from hevems_cli.model import advisor_maps
from hevems_cli.model.powertrain import Powertrain
from hevems_cli.numcsv import read_numeric_csv
from hevems_cli.paths import resolve_input

RPM = 2.0 * np.pi / 60.0


def _uniform(axis: np.ndarray, what: str) -> tuple[float, float]:
    d = np.diff(axis)
    if len(axis) < 2 or not np.allclose(d, d[0], rtol=1e-6, atol=1e-9):
        raise InputError(f"{what}: axis is not uniform: {axis[:5]}...")
    return float(axis[0]), float(d[0])


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """(header, float rows) of a map CSV: the shipped ones without pandas (hevems_cli/numcsv.py:
    ~0.3 s of CPU that `hev dp` saves), any other through `pandas.read_csv` as before."""
    plain = read_numeric_csv(path)
    if plain is not None:
        return plain
    import pandas as pd  # lazy: see above

    df = pd.read_csv(path)
    return [str(c) for c in df.columns], df.to_numpy(float)


def _read_map(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 2-D map CSV: first column = row axis, header (after the corner cell) = column axis."""
    header, data = _read_csv(path)
    cols = np.array([float(c) for c in header[1:]])
    return np.ascontiguousarray(data[:, 0]), cols, np.ascontiguousarray(data[:, 1:])


def _engine_tmax(maps: Path) -> tuple[np.ndarray, np.ndarray]:
    """The max-torque polynomial (input rad/s) evaluated on a fine uniform speed axis."""
    lines = (maps / "engine_max_torque_polynomial.csv").read_text().splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("c4"))
    coeffs = [float(x) for x in lines[header + 1].split(",")]
    w = np.arange(0.0, 4600.0 * RPM, 5.0 * RPM)
    return w, np.polyval(coeffs, w)


def bilinear(xa: np.ndarray, ya: np.ndarray, z: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Vectorised bilinear interpolation of z[i, j] on axes xa, ya, clamped at the edges."""
    xi = np.clip(np.searchsorted(xa, x, side="right") - 1, 0, len(xa) - 2)
    yi = np.clip(np.searchsorted(ya, y, side="right") - 1, 0, len(ya) - 2)
    fx = np.clip((x - xa[xi]) / (xa[xi + 1] - xa[xi]), 0.0, 1.0)
    fy = np.clip((y - ya[yi]) / (ya[yi + 1] - ya[yi]), 0.0, 1.0)
    return (
        z[xi, yi] * (1 - fx) * (1 - fy)
        + z[xi + 1, yi] * fx * (1 - fy)
        + z[xi, yi + 1] * (1 - fx) * fy
        + z[xi + 1, yi + 1] * fx * fy
    )


def optimal_operating_line(
    bsfc_w: np.ndarray,
    bsfc_t: np.ndarray,
    bsfc: np.ndarray,
    tmax_fn,
    n_min_rpm: float,
    n_max_rpm: float,
    p_max_w: float,
    speed_step_rpm: float,
    power_step_w: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(power W, speed rad/s, fuel g/s) of the minimum-fuel speed for each power on a grid."""
    powers = np.arange(0.0, p_max_w + 0.5 * power_step_w, power_step_w)
    speeds = np.arange(n_min_rpm, n_max_rpm + 1e-9, speed_step_rpm) * RPM
    torque = powers[:, None] / speeds[None, :]
    tmax = np.minimum(tmax_fn(speeds), bsfc_t[-1])
    # speeds as one row, broadcast inside `bilinear`: the speed axis' index and weight are computed
    # once per speed instead of once per (power, speed) pair (same per-element arithmetic, same bits)
    fuel = bilinear(bsfc_w, bsfc_t, bsfc, speeds[None, :], torque)
    fuel = fuel * powers[:, None] / 3.6e6
    fuel = np.where(torque <= tmax[None, :] + 1e-12, fuel, np.inf)
    best = np.argmin(fuel, axis=1)
    line_speed = speeds[best]
    line_speed[0] = speeds[0]
    line_fuel = fuel[np.arange(len(powers)), best]
    line_fuel[0] = 0.0
    if not np.all(np.isfinite(line_fuel)):
        bad = powers[~np.isfinite(line_fuel)][0]
        raise InputError(f"engine map: no speed in [{n_min_rpm}, {n_max_rpm}] rpm delivers {bad:.0f} W")
    return powers, line_speed, line_fuel


def _battery_table(cfg: VehicleConfig, maps: Path):
    """(SoC axis start, step, V_oc, R_discharge, R_charge) of battery_model=table; NaN placeholders
    for the constant model (the kernel's arrays must exist either way)."""
    if cfg.battery_model not in tuple(BatteryModel):  # a library caller's string (Hydra configs are typed)
        raise InputError(f"vehicle.battery_model: '{cfg.battery_model}' is not one of {', '.join(BatteryModel)}")
    if cfg.battery_model != BatteryModel.table:
        nan = np.full(2, np.nan)
        return 0.0, 1.0, nan, nan, nan
    try:
        if cfg.map_format == MapFormat.advisor:  # per-module ADVISOR table, scaled to the pack
            bt = advisor_maps.battery_table(maps / cfg.battery_table_file,
                                            advisor_maps.scalar(maps, "ess_module_num"))
        else:
            header, data = _read_csv(maps / cfg.battery_table_file)
            bt = {name: np.ascontiguousarray(data[:, i]) for i, name in enumerate(header)}
    except FileNotFoundError as exc:
        raise InputError(f"vehicle.maps_dir '{cfg.maps_dir}': missing map file {exc.filename}") from exc
    def column(name: str) -> np.ndarray:
        # a copy: pandas' copy-on-write hands out read-only views, and numba compiles every kernel
        # that takes the powertrain once more for a read-only array (signatures differ)
        return np.array(bt[name], dtype=float)

    bs0, bds = _uniform(column("SoC"), "battery SoC axis")
    return bs0, bds, column("Voc_V"), column("R_discharge_ohm"), column("R_charge_ohm")


@functools.lru_cache(maxsize=16)
def _build_cached(cfg_json: str) -> Powertrain:
    cfg = VehicleConfig(**json.loads(cfg_json))
    maps = resolve_input(cfg.maps_dir)
    if not maps.is_dir():
        raise InputError(f"vehicle.maps_dir: no such folder '{cfg.maps_dir}'")
    if cfg.map_format not in tuple(MapFormat):  # a library caller's string (Hydra configs are typed)
        raise InputError(f"vehicle.map_format: '{cfg.map_format}' is not one of {', '.join(MapFormat)}")
    try:
        if cfg.map_format == MapFormat.advisor:
            am = advisor_maps.load(maps)
            n_axis, t_axis, bsfc = am.bsfc_n_rpm, am.bsfc_t_nm, am.bsfc_gpkwh
            tw, tmax = am.tmax_w_radps, am.tmax_nm
            g1, m2 = am.mg1_tmax, am.mg2_tmax
            e1n, e1t, e1 = am.mg1_eta_n_rpm, am.mg1_eta_t_nm, am.mg1_eta
            e2n, e2t, e2 = am.mg2_eta_n_rpm, am.mg2_eta_t_nm, am.mg2_eta
        else:
            n_axis, t_axis, bsfc = _read_map(maps / "engine_bsfc_map_gpkWh.csv")
            tw, tmax = _engine_tmax(maps)
            g1 = _read_csv(maps / "generator_MG1_max_torque.csv")[1]
            m2 = _read_csv(maps / "motor_MG2_max_torque.csv")[1]
            e1n, e1t, e1 = _read_map(maps / "generator_MG1_eta_quarter_map.csv")
            e2n, e2t, e2 = _read_map(maps / "motor_MG2_eta_quarter_map.csv")
        w_axis = n_axis * RPM
    except FileNotFoundError as exc:
        raise InputError(f"vehicle.maps_dir '{cfg.maps_dir}': missing map file {exc.filename}") from exc

    def tmax_fn(w):
        return np.interp(w, tw, tmax)

    powers, line_w, _ = optimal_operating_line(
        w_axis, t_axis, bsfc, tmax_fn, cfg.engine_speed_min_rpm, cfg.engine_speed_max_rpm,
        cfg.engine_power_max_w, cfg.engine_line_speed_step_rpm, cfg.engine_line_power_step_w,
    )
    bw0, bdw = _uniform(w_axis, "engine BSFC speed axis")
    bt0, bdt = _uniform(t_axis, "engine BSFC torque axis")
    tw0, tdw = _uniform(tw, "engine max-torque axis")
    g1w0, g1dw = _uniform(g1[:, 0] * RPM, "MG1 max-torque axis")
    m2w0, m2dw = _uniform(m2[:, 0] * RPM, "MG2 max-torque axis")
    e1w0, e1dw = _uniform(e1n * RPM, "MG1 efficiency speed axis")
    e1t0, e1dt = _uniform(e1t, "MG1 efficiency torque axis")
    e2w0, e2dw = _uniform(e2n * RPM, "MG2 efficiency speed axis")
    e2t0, e2dt = _uniform(e2t, "MG2 efficiency torque axis")

    table = cfg.battery_model == BatteryModel.table
    bs0, bds, voc_t, rd_t, rc_t = _battery_table(cfg, maps)
    return Powertrain(
        mass_kg=cfg.mass_kg, rolling_coeff=cfg.rolling_coeff, drag_coeff=cfg.drag_coeff,
        frontal_area_m2=cfg.frontal_area_m2, air_density_kgpm3=cfg.air_density_kgpm3,
        gravity_mps2=cfg.gravity_mps2, wheel_radius_m=cfg.wheel_radius_m,
        final_drive_ratio=cfg.final_drive_ratio, ring_teeth=float(cfg.ring_teeth),
        sun_teeth=float(cfg.sun_teeth),
        pe_max_w=cfg.engine_power_max_w, we_min_radps=cfg.engine_speed_min_rpm * RPM,
        we_max_radps=cfg.engine_speed_max_rpm * RPM,
        bsfc_w0=bw0, bsfc_dw=bdw, bsfc_t0=bt0, bsfc_dt=bdt, bsfc_gpkwh=np.ascontiguousarray(bsfc),
        te_max_map_nm=float(t_axis[-1]), tmax_w0=tw0, tmax_dw=tdw, tmax_nm=np.ascontiguousarray(tmax),
        line_p0=float(powers[0]), line_dp=float(powers[1] - powers[0]),
        line_speed_radps=np.ascontiguousarray(line_w),
        mg1_w_max_radps=cfg.mg1_speed_max_rpm * RPM,
        mg1_eta_w0=e1w0, mg1_eta_dw=e1dw, mg1_eta_t0=e1t0, mg1_eta_dt=e1dt,
        mg1_eta=np.ascontiguousarray(e1), mg1_tmax_w0=g1w0, mg1_tmax_dw=g1dw,
        mg1_tmax_nm=np.ascontiguousarray(g1[:, 1]),
        mg2_w_max_radps=cfg.mg2_speed_max_rpm * RPM,
        mg2_eta_w0=e2w0, mg2_eta_dw=e2dw, mg2_eta_t0=e2t0, mg2_eta_dt=e2dt,
        mg2_eta=np.ascontiguousarray(e2), mg2_tmax_w0=m2w0, mg2_tmax_dw=m2dw,
        mg2_tmax_nm=np.ascontiguousarray(m2[:, 1]),
        battery_table=table, q_as=cfg.battery_capacity_ah * 3600.0, r0_ohm=cfg.battery_r0_ohm,
        voc_v=cfg.battery_voc_v, bt_soc0=bs0, bt_dsoc=bds, bt_voc_v=voc_t, bt_r_dis_ohm=rd_t,
        bt_r_chg_ohm=rc_t, pb_dis_max_w=cfg.battery_p_discharge_max_w,
        pb_chg_max_w=cfg.battery_p_charge_max_w, p_acc_w=cfg.accessory_power_w,
        soc_min=cfg.soc_min, soc_max=cfg.soc_max, fuel_lhv_jpg=cfg.fuel_lhv_jpg,
        warmup_on=bool(cfg.warmup), coolant_start_c=cfg.coolant_start_c, coolant_ambient_c=cfg.coolant_ambient_c,
        coolant_hot_c=cfg.coolant_hot_c, warmup_tau_s=cfg.warmup_tau_s, cold_fuel_penalty=cfg.cold_fuel_penalty,
        soak_tau_s=cfg.soak_tau_s,
    )


def vehicle_dict(cfg) -> dict:
    """A plain dict of a VehicleConfig, dataclass or DictConfig."""
    if isinstance(cfg, VehicleConfig):
        return asdict(cfg)
    return dict(OmegaConf.to_container(cfg, resolve=True))


def build_powertrain(cfg: VehicleConfig) -> Powertrain:
    """The numba-ready model of a vehicle (cached per distinct config)."""
    return _build_cached(json.dumps(vehicle_dict(cfg), sort_keys=True))


def model_hash(cfg: VehicleConfig) -> str:
    """Content hash of a vehicle: its config and the bytes of every map it reads."""
    h = hashlib.sha256(json.dumps(vehicle_dict(cfg), sort_keys=True).encode())
    maps = resolve_input(cfg.maps_dir)
    for f in sorted(maps.glob("*.csv")):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]
