"""Per-method figures of an evaluation: fuel, economy, both SoC corrections, % of DP, timing.

Definitions (docs/eval.md):

- `fuel_l_per_100km` = fuel_g / (1000 * density_kgpl) / distance_km * 100; `mpg` = 235.215 / L/100 km.
- `fuel_corrected_g` (DP method, exact for this model): fuel_g + F(SoC_0) - F(SoC_N), F the optimal
  fuel of DP with the final SoC pinned (`hevems_cli.dp.fuel_vs_final_soc`), linear in between.
- `fuel_corrected_equiv_g` (constant factor): fuel_g + (SoC_0 - SoC_N) * Q * V_oc / (eta * LHV).
- `pct_of_dp` = 100 * DP_corrected / method_corrected (both by the DP method): the method's
  SoC-corrected fuel economy as a percentage of DP's, like the seed's "% of DP"; DP is 100 by
  construction and a controller that burns 5 % more equivalent fuel scores 95.2.
  `pct_of_dp_equiv` is the same ratio with the constant-factor correction.
- `decision_us`: mean wall time of one `policy(k, soc)` call in the rollout (observation building
  and the network included; the powertrain model excluded).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pandas as pd

from hevems_cli import metrics as M
from hevems_cli.errors import HevError
from hevems_cli.model.api import trajectory_figures


@dataclass
class SocCorrection:
    """Both corrections of a fuel figure to the charge-sustaining equivalent (SoC_N = SoC_0)."""

    soc_initial: float
    curve_soc: np.ndarray  # DP's optimal fuel with the final SoC pinned at these values ...
    curve_fuel_g: np.ndarray  # ... (finite points only, at least two)
    equiv_g_per_soc: float

    def __post_init__(self) -> None:
        s = np.asarray(self.curve_soc, float)
        f = np.asarray(self.curve_fuel_g, float)
        keep = np.isfinite(s) & np.isfinite(f)
        s, f = s[keep], f[keep]
        order = np.argsort(s)
        self.curve_soc, self.curve_fuel_g = s[order], f[order]
        if len(self.curve_soc) < 2:
            raise HevError("SoC correction: DP's fuel-final-SoC curve has fewer than two feasible points")

    def fuel_at(self, soc_final: float) -> float:
        """F(SoC_N), DP's optimal fuel ending at SoC_N, interpolated as the correction does: the
        first curve point corrected from its own SoC to `soc_final` (F(s_0) + F(x) - F(s_0))."""
        return M.corrected_fuel_dp(float(self.curve_fuel_g[0]), float(self.curve_soc[0]), soc_final,
                                   self.curve_soc, self.curve_fuel_g)

    def dp(self, fuel_g: float, soc_final: float) -> float:
        return M.corrected_fuel_dp(fuel_g, soc_final, self.soc_initial, self.curve_soc, self.curve_fuel_g)

    def equivalence(self, fuel_g: float, soc_final: float) -> float:
        return M.corrected_fuel_equivalence(fuel_g, soc_final, self.soc_initial, self.equiv_g_per_soc)

    def dp_g_per_soc(self) -> float:
        """Slope of DP's curve around SoC_0: the exact method's grams per unit of SoC there."""
        h = 0.005
        return (self.dp(0.0, self.soc_initial - h) - self.dp(0.0, self.soc_initial + h)) / (2 * h)

    def covers(self, soc_final: float) -> bool:
        return bool(self.curve_soc[0] - 1e-9 <= soc_final <= self.curve_soc[-1] + 1e-9)


def curve_points(soc_initial: float, soc_finals, spacing: float, min_points: int, margin: float,
                 soc_min: float, soc_max: float, max_points: int = 25) -> np.ndarray:
    """Final-SoC values at which to pin DP: SoC_0 exactly, spanning every method's final SoC
    (plus `margin`), at most `spacing` apart unless that needs more than `max_points`."""
    finals = [float(x) for x in soc_finals if x is not None and math.isfinite(float(x))]
    lo = max(soc_min, min([soc_initial, *finals]) - margin)
    hi = min(soc_max, max([soc_initial, *finals]) + margin)
    spacing = max(spacing, (hi - lo) / max(1, max_points - 2))
    n_lo = max(1, math.ceil((soc_initial - lo) / spacing - 1e-9))
    n_hi = max(1, math.ceil((hi - soc_initial) / spacing - 1e-9))
    while n_lo + n_hi + 1 < min_points:
        n_lo, n_hi = n_lo + 1, n_hi + 1
    pts = np.round(soc_initial + spacing * np.arange(-n_lo, n_hi + 1), 9)
    return np.unique(np.clip(pts, soc_min, soc_max))


class TimedPolicy:
    """Wraps `policy(k, soc) -> W`, recording the wall time of each call in nanoseconds."""

    def __init__(self, policy):
        self.policy = policy
        self.ns: list[int] = []

    def __call__(self, k: int, soc: float) -> float:
        t0 = time.perf_counter_ns()
        p = self.policy(k, soc)
        self.ns.append(time.perf_counter_ns() - t0)
        return p

    def mean_us(self) -> float | None:
        return float(np.mean(self.ns)) / 1000.0 if self.ns else None

    def p99_us(self) -> float | None:
        return float(np.percentile(self.ns, 99)) / 1000.0 if self.ns else None


def engine_bsfc_mean_gpkwh(traj: pd.DataFrame) -> float | None:
    """Fuel per engine energy over the trip (g/kWh): how well the engine's points sit on the map."""
    dt = np.diff(np.append(traj["time_s"].to_numpy(float), np.nan))
    dt[-1] = dt[-2] if len(dt) > 1 else 1.0
    e_kwh = float(np.sum(np.clip(traj["p_engine_w"].to_numpy(float), 0.0, None) * dt)) / 3.6e6
    return float(traj["fuel_g"].sum()) / e_kwh if e_kwh > 0 else None


def score(traj: pd.DataFrame, distance_m: float, fuel_density_kgpl: float, corr: SocCorrection, *,
          kind: str, decision_us: float | None = None, decision_us_p99: float | None = None,
          train_wall_s: float | None = None, episodes: int | None = None) -> dict:
    """The flat figures of one method (pct_of_dp is added by `add_pct_of_dp` once DP is scored)."""
    f = trajectory_figures(traj, distance_m, fuel_density_kgpl)
    dist_km = f["distance_km"]
    corrected = corr.dp(f["fuel_g"], f["soc_final"])
    corrected_eq = corr.equivalence(f["fuel_g"], f["soc_final"])
    l100_corr = M.l_per_100km(corrected, dist_km, fuel_density_kgpl)
    return {
        "kind": kind,
        "fuel_g": f["fuel_g"],
        "fuel_l_per_100km": f["fuel_l_per_100km"],
        "mpg": f["mpg"],
        "soc_final": f["soc_final"],
        "fuel_corrected_g": corrected,
        "fuel_corrected_equiv_g": corrected_eq,
        "fuel_corrected_l_per_100km": l100_corr,
        "mpg_corrected": M.mpg(l100_corr),
        "soc_outside_curve": not corr.covers(f["soc_final"]),
        "pct_of_dp": None,
        "pct_of_dp_equiv": None,
        "train_wall_s": train_wall_s,
        "episodes": episodes,
        "decision_us": decision_us,
        "decision_us_p99": decision_us_p99,
        "engine_bsfc_mean_gpkwh": engine_bsfc_mean_gpkwh(traj),
        "engine_on_fraction": float((traj["p_engine_w"] > 0).mean()),
        "cost_total": f["cost_total"],
        "infeasible_steps": f["infeasible_steps"],
        "distance_km": dist_km,
    }


def add_pct_of_dp(methods: dict[str, dict], dp_name: str = "dp") -> None:
    """`pct_of_dp` = 100 * DP's corrected fuel / the method's corrected fuel (both corrections)."""
    ref = methods[dp_name]
    for m in methods.values():
        for key, corr_key in (("pct_of_dp", "fuel_corrected_g"), ("pct_of_dp_equiv", "fuel_corrected_equiv_g")):
            m[key] = 100.0 * ref[corr_key] / m[corr_key] if m[corr_key] > 0 else None
