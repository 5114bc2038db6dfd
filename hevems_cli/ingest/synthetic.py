"""Synthetic 10 Hz CAN/GPS logs in the seed's field list (no real ones are public).

How a log is made (docs/ingest.md, "Sample 10 Hz logs"):
1. real 1 Hz speed traces (ingested CMAP trips) are put end to end with a short idle between;
2. the project's own powertrain model follows that trace under the rule-based baseline
   (`hevems_cli.model.api.rollout` + `controllers.rule`); every powertrain channel (engine power,
   speed, torque; MG1/MG2 speed, torque, electric power; battery power, SoC; fuel rate; brake
   power) is the model's value for the 1 s step, held over the step's ten 0.1 s samples;
3. speed is interpolated linearly to 10 Hz (constant acceleration within a step, as the model
   assumes), then sensor noise (moving only: a wheel-speed sensor reads 0 at rest) and CAN
   quantisation are added; acceleration and odometer distance are logged the same way;
4. a GPS track (Chicago area) is dead-reckoned from the speed with a heading that turns at
   some stops and drifts gently, plus correlated receiver noise and 1e-6 deg quantisation.
`bad_log(kind, ...)` makes the deliberately broken files the tests feed to `hev ingest`.

The readers' counterpart, not a stage (no stage imports it): it writes what the `can10hz` source
reads. `hev bench ingest` makes its large log with it, the tests their logs, and
`python -m hevems_dev.samples` (a checkout only) the shipped samples in data/raw/can10hz_sample. It is
in the wheel because the benchmark, installed, needs it (docs/ARCHITECTURE.md, "Product and lab").
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import xlsxwriter

from hevems_cli.configs.common import ProblemConfig, VehicleConfig
from hevems_cli.configs.simulate import RuleControllerConfig
from hevems_cli.controllers.rule import rule_policy
from hevems_cli.cycles import Cycle
from hevems_cli.ingest.units import RPM_RADPS
from hevems_cli.model.api import prepare_steps, rollout
from hevems_cli.model.build import build_powertrain

TIME_COL = "Timestamp"
# logger header -> (trajectory column or special, SI -> logger factor, quantum, noise sigma)
COLUMNS = {
    "Time [s]": ("time", 1.0, 0.1, 0.0),
    "Speed [km/h]": ("speed", 3.6, 0.01, 0.05),
    "Acceleration [m/s^2]": ("accel", 1.0, 0.01, 0.05),
    "Distance [km]": ("distance", 1e-3, 0.001, 0.0),
    "Latitude [deg]": ("lat", 1.0, 1e-6, 0.0),
    "Longitude [deg]": ("lon", 1.0, 1e-6, 0.0),
    "Engine Power [kW]": ("p_engine_w", 1e-3, 0.01, 0.05),
    "Engine Speed [rpm]": ("engine_speed_radps", 1 / RPM_RADPS, 1.0, 2.0),
    "Engine Torque [Nm]": ("engine_torque_nm", 1.0, 0.1, 0.2),
    "MG1 Speed [rpm]": ("mg1_speed_radps", 1 / RPM_RADPS, 1.0, 2.0),
    "MG1 Torque [Nm]": ("mg1_torque_nm", 1.0, 0.1, 0.2),
    "MG2 Speed [rpm]": ("mg2_speed_radps", 1 / RPM_RADPS, 1.0, 2.0),
    "MG2 Torque [Nm]": ("mg2_torque_nm", 1.0, 0.1, 0.2),
    "MG1 Electric Power [kW]": ("p_mg1_el_w", 1e-3, 0.01, 0.05),
    "MG2 Electric Power [kW]": ("p_mg2_el_w", 1e-3, 0.01, 0.05),
    "Battery Power [kW]": ("p_battery_w", 1e-3, 0.01, 0.05),
    "SOC [%]": ("soc", 100.0, 0.01, 0.0),
    "Fuel Rate [g/s]": ("fuel_rate_gps", 1.0, 0.001, 0.002),
    "Brake Power [kW]": ("p_brake_w", 1e-3, 0.01, 0.0),
}
CHICAGO = (41.8781, -87.6298)
EARTH_RADIUS_M = 6371008.8


@dataclass
class Noise:
    rate_hz: float = 10.0
    gps_sigma_m: float = 1.5
    gps_tau_s: float = 10.0
    scale: float = 1.0  # multiplies every sensor noise sigma (0: a clean log)


def concat_cycles(cycles: list[Cycle], idle_s: float = 30.0) -> Cycle:
    """One continuous 1 Hz trace: the cycles end to end with `idle_s` of standstill between."""
    parts_t, parts_v, t0 = [], [], 0.0
    for i, c in enumerate(cycles):
        v = np.asarray(c.speed_mps, float)
        t = np.asarray(c.time_s, float) - c.time_s[0]
        if i:
            idle = np.arange(1.0, idle_s + 1.0)
            parts_t.append(t0 + idle)
            parts_v.append(np.zeros(len(idle)))
            t0 += idle_s
        parts_t.append(t0 + t + (1.0 if i else 0.0))
        parts_v.append(v)
        t0 = parts_t[-1][-1]
    t = np.concatenate(parts_t)
    return Cycle("+".join(c.name for c in cycles)[:60], t - t[0], np.concatenate(parts_v))


def model_channels(cycle: Cycle, vehicle=None, controller=None) -> pd.DataFrame:
    """The model's per-step powertrain signals on `cycle` under the rule-based baseline."""
    pt = build_powertrain(vehicle or VehicleConfig())
    # trace_miss: a real trace may ask a few steps more than the powertrain gives; the log then
    # shows what the model delivered there (the speed channel still shows the driven speed)
    steps = prepare_steps(pt, cycle, trace_miss=True)
    p = ProblemConfig()
    return rollout(pt, steps, rule_policy(controller or RuleControllerConfig(), steps, pt.pe_max_w),
                   p.soc_initial, p.soc_ref, p.delta)


def _quantise(x: np.ndarray, q: float) -> np.ndarray:
    """To a multiple of q (a power of ten), rounded so each value prints in its shortest form."""
    return np.round(np.round(x / q) * q, max(0, int(round(-np.log10(q)))))


def _gps_track(t: np.ndarray, v: np.ndarray, rng: np.random.Generator, noise: Noise) -> tuple[np.ndarray, np.ndarray]:
    dt_s = np.diff(t, prepend=t[0])
    moving = v > 0.2
    # turn by +-90 deg at some stops (a street grid), drift a little while moving
    stop_start = np.flatnonzero(np.diff(moving.astype(np.int8)) == -1)
    heading = np.full(len(t), rng.uniform(0, 2 * np.pi))
    turns = np.zeros(len(t))
    for i in stop_start:
        if rng.random() < 0.5:
            turns[i] = rng.choice([-np.pi / 2, np.pi / 2])
    drift = np.cumsum(rng.normal(0.0, 0.002, len(t)) * moving)
    heading = heading + np.cumsum(turns) + drift
    ds = v * dt_s
    north = np.cumsum(ds * np.cos(heading))
    east = np.cumsum(ds * np.sin(heading))
    # correlated receiver error (first-order Gauss-Markov), not white noise
    a = np.exp(-1.0 / (noise.gps_tau_s * noise.rate_hz))
    sig = noise.gps_sigma_m * noise.scale * np.sqrt(1 - a * a)
    err = np.zeros((len(t), 2))
    w = rng.normal(0.0, 1.0, (len(t), 2)) * sig
    for k in range(1, len(t)):
        err[k] = a * err[k - 1] + w[k]
    lat0, lon0 = CHICAGO
    lat = lat0 + np.degrees((north + err[:, 0]) / EARTH_RADIUS_M)
    lon = lon0 + np.degrees((east + err[:, 1]) / (EARTH_RADIUS_M * np.cos(np.radians(lat0))))
    return lat, lon


def make_log(cycle: Cycle, start: dt.datetime, seed: int = 0, noise: Noise | None = None,
             traj: pd.DataFrame | None = None) -> pd.DataFrame:
    """A 10 Hz log (logger headers, logger units) that follows the 1 Hz `cycle`."""
    noise = noise or Noise()
    rng = np.random.default_rng(seed)
    traj = model_channels(cycle) if traj is None else traj
    t1, v1 = cycle.time_s - cycle.time_s[0], cycle.speed_mps
    n = int(round(t1[-1] * noise.rate_hz)) + 1
    t = np.arange(n) / noise.rate_hz
    v = np.interp(t, t1, v1)
    k = np.clip(np.searchsorted(t1, t, side="right") - 1, 0, len(traj) - 1)  # the step each sample is in
    accel = np.diff(v1)[k] / np.diff(t1)[k]
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    lat, lon = _gps_track(t, v, rng, noise)
    frac = np.clip((t - t1[k]) / np.diff(t1)[k], 0.0, 1.0)
    soc = traj["soc"].to_numpy()[k] * (1 - frac) + traj["soc_next"].to_numpy()[k] * frac
    base = {"time": t, "speed": v, "accel": accel, "distance": dist, "lat": lat, "lon": lon, "soc": soc}
    out = {TIME_COL: pd.Timestamp(start) + pd.to_timedelta(np.round(t * 1000).astype(np.int64), unit="ms")}
    for header, (what, f, q, sigma) in COLUMNS.items():
        x = (base[what] if what in base else traj[what].to_numpy()[k]) * f
        if sigma and noise.scale:
            # a sensor reads exactly 0 when its quantity is 0 (engine off, standing still)
            x = np.where(x != 0, x + rng.normal(0.0, sigma * noise.scale, n), 0.0)
            if what == "speed":
                x = np.maximum(x, 0.0)
        out[header] = _quantise(x, q)
    return pd.DataFrame(out)


def write_xlsx(df: pd.DataFrame, path: Path, sheets: list[tuple[str, slice]] | None = None) -> Path:
    """An Excel workbook the way loggers export: a header row, date-time cells, plain numbers."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sheets = sheets or [("Log", slice(0, len(df)))]
    wb = xlsxwriter.Workbook(str(path), {"constant_memory": True})
    # a fixed creation date keeps the bytes (and so the sha256 the catalog is keyed by) reproducible
    first = df[TIME_COL].iloc[0].to_pydatetime() if len(df) else dt.datetime(2000, 1, 1)
    # the title names the generator's old module: the shipped samples' bytes (and sha256) stay as they are
    wb.set_properties({"title": "SYNTHETIC 10 Hz CAN/GPS log (hevems_cli.ingest.generate)", "created": first})
    fmt = wb.add_format({"num_format": "yyyy-mm-dd hh:mm:ss.000"})
    cols = list(df.columns)
    for name, sl in sheets:
        ws = wb.add_worksheet(name)
        part = df.iloc[sl]
        if len(part) == 0 and sl.start is None:
            continue  # an empty sheet: not even a header
        ws.write_row(0, 0, cols)
        times = list(part[TIME_COL]) if TIME_COL in part else None  # Timestamps are datetimes
        values = part[[c for c in cols if c != TIME_COL]].to_numpy(float)
        ti = cols.index(TIME_COL) if TIME_COL in cols else None
        other = [i for i, c in enumerate(cols) if c != TIME_COL]
        contiguous = other == list(range(other[0], other[0] + len(other))) if other else True
        for r in range(len(part)):
            if ti is not None:
                ws.write_datetime(r + 1, ti, times[r], fmt)
            row = values[r]
            if contiguous:
                ws.write_row(r + 1, other[0], [None if x != x else float(x) for x in row])
            else:
                for j, x in zip(other, row, strict=True):
                    if x == x:
                        ws.write_number(r + 1, j, float(x))
    wb.close()
    return path


def write_csv(df: pd.DataFrame, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = df.copy()
    if TIME_COL in out:
        out[TIME_COL] = out[TIME_COL].dt.strftime("%Y-%m-%d %H:%M:%S.%f").str[:-3]
    out.to_csv(path, index=False, float_format="%.10g")
    return path


BAD_KINDS = ("truncated", "corrupt", "empty_sheet", "missing_column", "text_in_numeric", "time_backwards",
             "duplicated_rows", "unit_mismatch", "gps_dropout_30s", "row_dropout_30s", "nan_run_short",
             "nan_run_long", "gps_jump", "speed_spike")


def bad_log(kind: str, df: pd.DataFrame, path: Path, rate_hz: float = 10.0) -> Path:
    """Write `df` as an .xlsx broken in one known way (see BAD_KINDS); the tests expect each."""
    path = Path(path)
    df = df.copy()
    mid = len(df) // 2
    n30 = int(30 * rate_hz)
    if kind in ("truncated", "corrupt"):
        write_xlsx(df, path)
        data = path.read_bytes()
        if kind == "truncated":
            data = data[: len(data) // 2]
        else:  # same length, garbage in the middle (the zip's entries no longer inflate)
            data = data[:200] + bytes(np.random.default_rng(1).integers(0, 256, len(data) - 400, dtype=np.uint8)) \
                + data[-200:]
        path.write_bytes(data)
        return path
    if kind == "empty_sheet":
        return write_xlsx(df.iloc[:0], path, [("Log", slice(None, 0))])
    if kind == "missing_column":
        df = df.drop(columns=["Speed [km/h]"])
    elif kind == "text_in_numeric":
        df["Speed [km/h]"] = df["Speed [km/h]"].astype(object)
        df.loc[mid, "Speed [km/h]"] = "n/a"
    elif kind == "time_backwards":
        # the logger clock stepped back 60 s in the middle (a GPS time resync)
        df.loc[mid:, TIME_COL] = df.loc[mid:, TIME_COL] - pd.Timedelta(seconds=60)
    elif kind == "duplicated_rows":
        dup = df.iloc[mid:mid + 50]
        df = pd.concat([df.iloc[:mid + 50], dup, df.iloc[mid + 50:]]).sort_index(kind="stable").reset_index(drop=True)
    elif kind == "unit_mismatch":
        df["Speed [km/h]"] = _quantise(df["Speed [km/h]"] / 3.6, 0.01)  # m/s under a km/h header
    elif kind == "gps_dropout_30s":
        df.loc[mid:mid + n30 - 1, ["Latitude [deg]", "Longitude [deg]"]] = np.nan
    elif kind == "row_dropout_30s":
        df = df.drop(index=range(mid, mid + n30)).reset_index(drop=True)
    elif kind == "nan_run_short":
        df.loc[mid:mid + int(3 * rate_hz) - 1, "Speed [km/h]"] = np.nan  # 3 s: repaired
    elif kind == "gps_jump":
        df.loc[mid:mid + int(rate_hz) - 1, "Latitude [deg]"] += 0.003  # 1 s of fixes ~330 m north
    elif kind == "speed_spike":
        df.loc[mid, "Speed [km/h]"] = 400.0  # one impossible sample (a CAN bit error)
    elif kind == "nan_run_long":
        df.loc[mid:mid + n30 - 1, "Speed [km/h]"] = np.nan  # 30 s: longer than can10hz's 10 s limit
    else:
        raise ValueError(f"unknown bad-file kind {kind!r} (have {BAD_KINDS})")
    if kind == "text_in_numeric":
        return _write_xlsx_mixed(df, path)
    return write_xlsx(df, path)


def _write_xlsx_mixed(df: pd.DataFrame, path: Path) -> Path:
    """Like write_xlsx, but cells may hold text (xlsxwriter's generic write)."""
    wb = xlsxwriter.Workbook(str(path))
    fmt = wb.add_format({"num_format": "yyyy-mm-dd hh:mm:ss.000"})
    ws = wb.add_worksheet("Log")
    ws.write_row(0, 0, list(df.columns))
    for r, row in enumerate(df.itertuples(index=False), start=1):
        for j, x in enumerate(row):
            if isinstance(x, pd.Timestamp):
                ws.write_datetime(r, j, x.to_pydatetime(), fmt)
            elif isinstance(x, str):
                ws.write_string(r, j, x)
            elif x == x:
                ws.write_number(r, j, float(x))
    wb.close()
    return path
