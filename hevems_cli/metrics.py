"""Fuel-economy units, the one definition used by the model's figures, training, evaluation and
reports: grams <-> litres, L/100 km, US MPG. (The SoC correction of a fuel figure against DP lives
in `hevems_cli.dp.soc_correction`.)"""

from __future__ import annotations

import math

# US MPG * L/100 km = 100 km * 3.785411784 L/gal / 1.609344 km/mi = 235.215
MPG_TIMES_L_PER_100KM = 235.215
G_PER_KG = 1000.0
# charge-sustaining: |SoC_N - SoC_0| at most this (issue 10's bound; training's deployable
# evaluations, the convergence bench and the eval reports all use it)
CHARGE_SUSTAINING_SOC = 0.02


def fuel_g_to_l(fuel_g: float, fuel_density_kgpl: float) -> float:
    """Litres of fuel of a mass in grams."""
    return fuel_g / (fuel_density_kgpl * G_PER_KG)


def fuel_l_to_g(fuel_l: float, fuel_density_kgpl: float) -> float:
    """Grams of fuel of a volume in litres."""
    return fuel_l * fuel_density_kgpl * G_PER_KG


def l_per_100km(fuel_g: float, distance_km: float, fuel_density_kgpl: float) -> float:
    """Fuel consumption in L/100 km (NaN for no distance)."""
    if distance_km <= 0:
        return float("nan")
    return fuel_g_to_l(fuel_g, fuel_density_kgpl) / distance_km * 100.0


def mpg(l_per_100: float) -> float:
    """US miles per gallon of a consumption in L/100 km (inf for none)."""
    return MPG_TIMES_L_PER_100KM / l_per_100 if l_per_100 > 0 else float("inf")


def finite_or_none(x) -> float | None:
    """`x` as a float, None when it is missing, not a number or not finite (summaries read back)."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None
