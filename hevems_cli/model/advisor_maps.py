"""Read NREL ADVISOR component tables (the 1st-generation Japanese Prius, THS-I) for `build.py`.

`build.py` needs every map on a uniform, non-negative |speed| x |torque| grid (the njit
interpolators use start + step). ADVISOR's tables are on non-uniform axes, the engine's in
rpm x lb-ft as a fuel *rate* (g/s), the machines' over signed speed and torque. This module:

- converts units (lb-ft x 1.356 = N*m, the factor the ADVISOR file itself uses),
- resamples each table onto a uniform grid that contains every original node, by the same
  piecewise-(bi)linear interpolation ADVISOR applies, so the loaded table equals the raw one at
  every raw node and reproduces ADVISOR's interpolation at every grid node (except where noted),
- rebuilds the fuel-map cells where a row has levelled off (the source model's wide-open-throttle
  fuel rate, reached 2-3 lb-ft below ADVISOR's own max-torque curve) on that row's Willans line,
  which also gives the no-load fuel rate at T = 0,
- turns the fuel-rate map into BSFC g/kWh = fuel_gps * 3.6e6 / (w * T) for T > 0,
- keeps the motoring quadrant (w >= 0, T >= 0) of the efficiency maps after checking that the
  tables are mirror-symmetric (the model has one map per machine for motoring and generating),
  and applies the 0.95 inverter multiplier the MC/GC files apply to their raw values,
- scales the per-module battery table to the pack (`ess_module_num` modules in series).

Choices and gaps are documented in docs/vehicles.md.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from hevems_cli.errors import InputError

if TYPE_CHECKING:  # imported where a table is built: `hev dp` runs without pandas (~0.3 s CPU)
    import pandas as pd

RPM = 2.0 * np.pi / 60.0
LBFT_NM = 1.356  # lbft2Nm in FC_PRIUS_JPN.m
MACHINE_EFF_MULTIPLIER = 0.95  # "0.95 for inverter": MC_PRIUS_JPN.m and GC_PRIUS_JPN.m scale their maps

FUEL_MAP = "FC_PRIUS_JPN_fuel_map_gps.csv"
ENGINE_TMAX = "FC_PRIUS_JPN_max_torque.csv"
MC_EFF = "MC_PRIUS_JPN_eff_map.csv"
MC_TMAX = "MC_PRIUS_JPN_max_torque.csv"
GC_EFF = "GC_PRIUS_JPN_eff_map.csv"
GC_TMAX = "GC_PRIUS_JPN_max_torque.csv"
SCALARS = "vehicle_driveline_scalars.csv"

# resampling steps; each must put a grid point on every node of its table (checked)
ENGINE_SPEED_STEP_RPM = 50.0  # raw nodes every 250 rpm (500 between 3500 and 4000)
ENGINE_TORQUE_STEP_LBFT = 0.1  # raw nodes at 6.3, 12.5, 18.8, ... lb-ft (steps of 6.2 or 6.3)
MACHINE_EFF_SPEED_STEP_RPM = 500.0
MACHINE_EFF_TORQUE_STEP_NM = 5.0
MC_TMAX_SPEED_STEP_RPM = 5.0  # nodes every 235 rpm to 4230, then 6000
GC_TMAX_SPEED_STEP_RPM = 500.0
# a column-to-column rise this far below the row's median rise marks the start of the clipped tail
# (genuine rises agree to 1e-4 g/s, the table's rounding; the smallest shortfall in the file is 0.02)
CLIP_TOL_GPS = 5e-4


class AdvisorMaps(NamedTuple):
    """The arrays `build._build_cached` reads from a THS-II map folder, from ADVISOR tables."""

    bsfc_n_rpm: np.ndarray  # uniform engine speed axis (rpm)
    bsfc_t_nm: np.ndarray  # uniform engine torque axis (N*m), starts at 0
    bsfc_gpkwh: np.ndarray  # [speed, torque]
    tmax_w_radps: np.ndarray  # uniform speed axis of the engine max-torque table (rad/s)
    tmax_nm: np.ndarray
    mg1_tmax: np.ndarray  # [n, 2]: |speed| rpm (uniform), max |torque| N*m
    mg2_tmax: np.ndarray
    mg1_eta_n_rpm: np.ndarray
    mg1_eta_t_nm: np.ndarray
    mg1_eta: np.ndarray  # [|speed|, |torque|], multiplier applied
    mg2_eta_n_rpm: np.ndarray
    mg2_eta_t_nm: np.ndarray
    mg2_eta: np.ndarray


# ---------------------------------------------------------------- reading


def read_table(path: Path) -> pd.DataFrame:
    """A CSV with leading comment lines ('#' or '"#'); header = the first other line."""
    lines = Path(path).read_text().splitlines()
    body = [ln for ln in lines if not ln.lstrip('"').startswith("#")]
    import pandas as pd  # lazy: see TYPE_CHECKING above

    return pd.read_csv(io.StringIO("\n".join(body)))


def read_map(path: Path) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
    """(corner label, row axis, column axis, values) of a 2-D table CSV."""
    df = read_table(path)
    try:
        cols = np.array([float(c) for c in df.columns[1:]])
        rows = df.iloc[:, 0].to_numpy(float)
        vals = df.iloc[:, 1:].to_numpy(float)
    except ValueError as exc:
        raise InputError(f"{Path(path).name}: not a numeric 2-D table ({exc})") from exc
    for axis, what in ((rows, "row"), (cols, "column")):
        if np.any(np.diff(axis) <= 0):
            raise InputError(f"{Path(path).name}: {what} axis is not increasing")
    if np.any(~np.isfinite(vals)):
        raise InputError(f"{Path(path).name}: table has empty or non-numeric cells")
    return str(df.columns[0]), rows, cols, vals


def scalar(maps: Path, name: str) -> float:
    """A numeric value of vehicle_driveline_scalars.csv by its parameter name."""
    df = read_table(maps / SCALARS)
    hit = df.loc[df["parameter"] == name, "value"]
    if len(hit) != 1:
        raise InputError(f"{SCALARS}: expected one row '{name}', found {len(hit)}")
    return float(hit.iloc[0])


# ---------------------------------------------------------------- uniform resampling


def uniform_grid(nodes: np.ndarray, step: float, what: str, start: float | None = None) -> np.ndarray:
    """start (default: first node), start + step, ... up to the last node; every node on it."""
    x0 = float(nodes[0]) if start is None else float(start)
    n = int(round((float(nodes[-1]) - x0) / step))
    grid = x0 + step * np.arange(n + 1)
    k = (nodes - x0) / step
    if abs(grid[-1] - nodes[-1]) > 1e-9 * max(1.0, abs(nodes[-1])) or not np.allclose(k, np.round(k), atol=1e-6):
        raise InputError(f"{what}: a step of {step} does not reach every node of {nodes}")
    return grid


def resample_2d(rows: np.ndarray, cols: np.ndarray, z: np.ndarray, new_rows: np.ndarray,
                new_cols: np.ndarray) -> np.ndarray:
    """Bilinear interpolation of z[rows, cols] at every (new_rows x new_cols) grid point.

    Bilinear interpolation on a rectangular grid is separable: linear along the columns of each
    row, then linear along the rows. The new axes lie within the old ones.
    """
    along_cols = np.array([np.interp(new_cols, cols, z[i]) for i in range(len(rows))])
    return np.array([np.interp(new_rows, rows, along_cols[:, j]) for j in range(len(new_cols))]).T


def _positive_quadrant(path: Path, rows: np.ndarray, cols: np.ndarray, z: np.ndarray, signed_rows: bool):
    """The w >= 0, T >= 0 quarter of a signed map, after checking it mirrors the other quarters."""
    name = Path(path).name
    if not (np.allclose(cols, -cols[::-1]) and np.allclose(z, z[:, ::-1])):
        raise InputError(f"{name}: efficiency is not symmetric in torque; the model has one map for "
                         "motoring and generating")
    if signed_rows and not (np.allclose(rows, -rows[::-1]) and np.allclose(z, z[::-1, :])):
        raise InputError(f"{name}: efficiency is not symmetric in speed")
    r = rows >= 0
    c = cols >= 0
    return rows[r], cols[c], z[np.ix_(r, c)]


# ---------------------------------------------------------------- components


def willans_fit(t: np.ndarray, fuel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row of a fuel-rate map: (clipped mask, intercept a, slope b) of fuel = a + b * T.

    The FC_PRIUS_JPN rows rise by the same amount from column to column (a Willans line: constant
    to +-1e-4 g/s, the table's rounding) until the source model's wide-open-throttle fuel rate,
    which then repeats; the cell where the rise falls short and all after it are "clipped". a and b
    are the least-squares line through the other cells of the row.
    """
    clipped = np.zeros(fuel.shape, bool)
    a = np.empty(fuel.shape[0])
    b = np.empty(fuel.shape[0])
    for i, row in enumerate(fuel):
        rise = np.diff(row)
        short = np.flatnonzero(rise < np.median(rise) - CLIP_TOL_GPS)
        if len(short):
            clipped[i, short[0] + 1:] = True
        keep = ~clipped[i]
        if keep.sum() < 3:
            raise InputError(f"{FUEL_MAP}: row {i} has fewer than 3 unclipped cells")
        b[i], a[i] = np.polyfit(t[keep], row[keep], 1)
    return clipped, a, b


def engine_bsfc(maps: Path, reconstruct_clipped: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(speed rpm, torque N*m, BSFC g/kWh) on a uniform grid from the g/s fuel-rate map.

    Each row's clipped cells (see `willans_fit`) are replaced by its Willans line (unless
    `reconstruct_clipped` is false: ADVISOR's table as is), and the line also gives the fuel rate
    at T = 0 (the no-load fuel rate) below the lowest tabulated torque. The fuel rate is then
    interpolated bilinearly over rpm x lb-ft, as ADVISOR does, onto the uniform grid, and
    BSFC = fuel * 3.6e6 / (w * T) for T > 0. The T = 0 column, where BSFC is infinite, repeats the
    first positive-torque column (below one grid step, 0.136 N*m, the fuel rate then falls to 0).
    """
    path = maps / FUEL_MAP
    corner, n_rpm, t_lbft, fuel = read_map(path)
    if "rpm" not in corner or "lbft" not in corner:
        raise InputError(f"{FUEL_MAP}: expected rpm rows and lb-ft columns, header says '{corner}'")
    if t_lbft[0] <= 0 or np.any(fuel <= 0):
        raise InputError(f"{FUEL_MAP}: expected positive torques and fuel rates")
    clipped, a, b = willans_fit(t_lbft, fuel)
    if np.any(a <= 0):
        raise InputError(f"{FUEL_MAP}: fuel rate extrapolated to zero torque is not positive")
    if reconstruct_clipped:
        fuel = np.where(clipped, a[:, None] + b[:, None] * t_lbft[None, :], fuel)
    t_ext = np.concatenate([[0.0], t_lbft])
    f_ext = np.column_stack([a, fuel])
    grid_n = uniform_grid(n_rpm, ENGINE_SPEED_STEP_RPM, f"{FUEL_MAP} speed axis")
    grid_t_lbft = uniform_grid(t_ext, ENGINE_TORQUE_STEP_LBFT, f"{FUEL_MAP} torque axis")
    f_grid = resample_2d(n_rpm, t_ext, f_ext, grid_n, grid_t_lbft)
    grid_t = grid_t_lbft * LBFT_NM
    power_w = (grid_n * RPM)[:, None] * grid_t[None, :]
    bsfc = np.empty_like(f_grid)
    bsfc[:, 1:] = f_grid[:, 1:] * 3.6e6 / power_w[:, 1:]
    bsfc[:, 0] = bsfc[:, 1]
    return grid_n, grid_t, bsfc


def engine_max_torque(maps: Path) -> tuple[np.ndarray, np.ndarray]:
    """(speed rad/s, max torque N*m) on a uniform axis over the tabulated range."""
    df = read_table(maps / ENGINE_TMAX)
    n = df["speed_rpm"].to_numpy(float)
    t = df["max_torque_lbft"].to_numpy(float) * LBFT_NM
    if "max_torque_Nm(=lbft*1.356)" in df and not np.allclose(t, df["max_torque_Nm(=lbft*1.356)"], atol=1e-3):
        raise InputError(f"{ENGINE_TMAX}: the N*m column disagrees with lb-ft x {LBFT_NM}")
    grid = uniform_grid(n, ENGINE_SPEED_STEP_RPM, f"{ENGINE_TMAX} speed axis")
    return grid * RPM, np.interp(grid, n, t)


def machine_efficiency(maps: Path, file: str, signed_speed: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(|speed| rpm, |torque| N*m, efficiency x 0.95) on a uniform quarter grid."""
    path = maps / file
    _, rows, cols, z = read_map(path)
    rows, cols, z = _positive_quadrant(path, rows, cols, z, signed_speed)
    grid_n = uniform_grid(rows, MACHINE_EFF_SPEED_STEP_RPM, f"{file} speed axis")
    grid_t = uniform_grid(cols, MACHINE_EFF_TORQUE_STEP_NM, f"{file} torque axis")
    eta = resample_2d(rows, cols, z, grid_n, grid_t) * MACHINE_EFF_MULTIPLIER
    if np.any(eta <= 0) or np.any(eta > 1):
        raise InputError(f"{file}: efficiency outside (0, 1]")
    return grid_n, grid_t, eta


def machine_max_torque(maps: Path, file: str, step_rpm: float) -> np.ndarray:
    """[n, 2] (|speed| rpm on a uniform axis from 0, max torque N*m); a signed table must mirror."""
    df = read_table(maps / file)
    n = df["speed_rpm"].to_numpy(float)
    t = df["max_torque_Nm"].to_numpy(float)
    if n[0] < 0:
        if not (np.allclose(n, -n[::-1]) and np.allclose(t, t[::-1])):
            raise InputError(f"{file}: max torque is not symmetric in speed")
        keep = n >= 0
        n, t = n[keep], t[keep]
    grid = uniform_grid(n, step_rpm, f"{file} speed axis", start=0.0)
    return np.column_stack([grid, np.interp(grid, n, t)])


def battery_table(path: Path, module_num: float) -> pd.DataFrame:
    """Pack V_oc(SoC), R_dis(SoC), R_chg(SoC): `module_num` modules in series (V and R x N)."""
    df = read_table(path)
    import pandas as pd  # lazy: see TYPE_CHECKING above

    pack = pd.DataFrame({
        "SoC": df["SoC"].to_numpy(float),
        "Voc_V": df["Voc_V_module"].to_numpy(float) * module_num,
        "R_discharge_ohm": df["R_dis_ohm_module"].to_numpy(float) * module_num,
        "R_charge_ohm": df["R_chg_ohm_module"].to_numpy(float) * module_num,
    })
    derived = {"Voc_V": "Voc_V_pack40(derived)", "R_discharge_ohm": "R_dis_ohm_pack40(derived)",
               "R_charge_ohm": "R_chg_ohm_pack40(derived)"}
    if module_num == 40:
        for ours, theirs in derived.items():
            if theirs in df and not np.allclose(pack[ours], df[theirs], rtol=1e-4):
                raise InputError(f"{Path(path).name}: 40 x module '{ours}' disagrees with '{theirs}'")
    return pack


def load(maps: Path) -> AdvisorMaps:
    """All machine and engine tables of an ADVISOR map folder."""
    n, t, bsfc = engine_bsfc(maps)
    tw, tmax = engine_max_torque(maps)
    e1n, e1t, e1 = machine_efficiency(maps, GC_EFF, signed_speed=True)
    e2n, e2t, e2 = machine_efficiency(maps, MC_EFF, signed_speed=False)
    return AdvisorMaps(
        bsfc_n_rpm=n, bsfc_t_nm=t, bsfc_gpkwh=bsfc, tmax_w_radps=tw, tmax_nm=tmax,
        mg1_tmax=machine_max_torque(maps, GC_TMAX, GC_TMAX_SPEED_STEP_RPM),
        mg2_tmax=machine_max_torque(maps, MC_TMAX, MC_TMAX_SPEED_STEP_RPM),
        mg1_eta_n_rpm=e1n, mg1_eta_t_nm=e1t, mg1_eta=e1, mg2_eta_n_rpm=e2n, mg2_eta_t_nm=e2t, mg2_eta=e2,
    )
