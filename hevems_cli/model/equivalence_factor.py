"""What stored charge is worth in fuel: the equivalence factor of ECMS-type controllers and of the
reward shaping, from vehicle data only (no DP, no training)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hevems_cli.model import powertrain
from hevems_cli.model.powertrain import engine_operating_point


def engine_g_per_soc(pt) -> float:
    """Fuel (g) worth one unit of SoC at the engine's best efficiency: Q * V_oc / (eta_max * LHV),
    eta_max from the lowest BSFC on the optimal operating line (vehicle data only, no DP)."""
    pe = np.arange(1000.0, pt.pe_max_w + 1.0, 100.0)
    bsfc_gpkwh = min(engine_operating_point(pt, p)[2] * 3.6e6 / p for p in pe)
    eta = 3.6e6 / (bsfc_gpkwh * pt.fuel_lhv_jpg)
    voc = float(np.mean(pt.bt_voc_v)) if pt.battery_table else pt.voc_v
    return float(pt.q_as * voc / (eta * pt.fuel_lhv_jpg))


def kinetic_soc_per_m2ps2(pt) -> float:
    """SoC the vehicle's kinetic energy would be worth if all of it reached the battery, per (m/s)^2:
    m / (2 Q V_oc). A `kinetic_fraction` of it (the share a stop recovers through the motor and
    battery) is the charge a controller can expect back when it brakes from that speed."""
    voc = float(np.mean(pt.bt_voc_v)) if pt.battery_table else pt.voc_v
    return float(pt.mass_kg / (2.0 * pt.q_as * voc))


@njit(cache=True)
def ecms_engine_power(pt, vbar, force, pd, dt, soc, lam, grid_step_w, hard_window, soc_low, soc_high, out):
    """The grid engine power minimising fuel_g - lam * dSoC among those feasible at `soc`.

    Ties go to the lower power. Braking and standstill (P_d <= 0): 0 (the model forces it).
    -1.0 when no grid power is feasible (the rollout's projection then decides).
    """
    if pd <= 0.0:
        return 0.0
    n = int(math.floor(pt.pe_max_w / grid_step_w + 1e-9)) + 1
    if n * grid_step_w < pt.pe_max_w + 0.5 * grid_step_w:
        n += 1  # the engine maximum is always a candidate
    lo = min(soc, soc_low)
    hi = max(soc, soc_high)
    best, best_j = -1.0, math.inf
    kept, kept_j = -1.0, math.inf  # best among candidates that respect the hard window
    for i in range(n):
        pe = min(i * grid_step_w, pt.pe_max_w)
        ok, nxt, fuel = powertrain.step_outcome(pt, vbar, force, pd, dt, pe, soc, out)
        if not ok:
            continue
        j = fuel - lam * (nxt - soc)
        if j < best_j:
            best, best_j = pe, j
        if hard_window and lo <= nxt <= hi and j < kept_j:
            kept, kept_j = pe, j
    if hard_window and kept >= 0.0:
        return kept
    return best
