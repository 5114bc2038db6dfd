"""Fuel-economy figures and SoC correction, shared by training, evaluation and reports.

Two SoC corrections of a controller's fuel to the charge-sustaining equivalent (seed Table 3
normalises this way):

- `equivalence`: the battery energy difference (SoC_0 - SoC_N) * Q * V_oc at a constant
  engine-to-battery efficiency `eta` (default 0.30) and the fuel's LHV. For the Prius defaults
  this is 8.1 Ah * 3600 * 200 V / (0.30 * 42.6 kJ/g) = 456 g per unit SoC.
- `dp`: exact for this model: DP's optimal fuel as a function of the final SoC, F(s), from
  `hevems_cli.dp.fuel_vs_final_soc`; the correction is F(SoC_0) - F(SoC_N), the extra fuel the
  optimal controller needs to end at SoC_0 instead of SoC_N.
"""

from __future__ import annotations

import numpy as np

MPG_TIMES_L_PER_100KM = 235.215


def l_per_100km(fuel_g: float, distance_km: float, fuel_density_kgpl: float) -> float:
    if distance_km <= 0:
        return float("nan")
    return fuel_g / (fuel_density_kgpl * 1000.0) / distance_km * 100.0


def mpg(l_per_100: float) -> float:
    return MPG_TIMES_L_PER_100KM / l_per_100 if l_per_100 > 0 else float("inf")


def equivalence_g_per_soc(capacity_ah: float, voc_v: float, lhv_jpg: float, eta: float = 0.30) -> float:
    """Fuel grams worth one unit of SoC at a constant conversion efficiency."""
    return capacity_ah * 3600.0 * voc_v / (eta * lhv_jpg)


def corrected_fuel_equivalence(fuel_g: float, soc_final: float, soc_initial: float, g_per_soc: float) -> float:
    return fuel_g + (soc_initial - soc_final) * g_per_soc


def corrected_fuel_dp(fuel_g: float, soc_final: float, soc_initial: float, curve_soc: np.ndarray,
                      curve_fuel_g: np.ndarray) -> float:
    """Correction from DP's fuel-final-SoC curve (linear interpolation; extrapolated linearly
    from the end segments when SoC_N lies outside the curve)."""
    s = np.asarray(curve_soc, float)
    f = np.asarray(curve_fuel_g, float)
    order = np.argsort(s)
    s, f = s[order], f[order]

    def F(x: float) -> float:
        if x < s[0]:
            return float(f[0] + (x - s[0]) * (f[1] - f[0]) / (s[1] - s[0]))
        if x > s[-1]:
            return float(f[-1] + (x - s[-1]) * (f[-1] - f[-2]) / (s[-1] - s[-2]))
        return float(np.interp(x, s, f))

    return fuel_g + F(soc_initial) - F(soc_final)


def vehicle_g_per_soc(vehicle_cfg, eta: float = 0.30) -> float:
    """The constant equivalence factor of a vehicle config (nominal V_oc for the table battery)."""
    return equivalence_g_per_soc(vehicle_cfg.battery_capacity_ah, vehicle_cfg.battery_voc_v,
                                 vehicle_cfg.fuel_lhv_jpg, eta)


def gap_to_dp_pct(fuel_corrected_g: float, dp_fuel_g: float) -> float:
    return 100.0 * (fuel_corrected_g - dp_fuel_g) / dp_fuel_g
