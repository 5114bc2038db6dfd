"""Per-method figures of an evaluation: fuel, economy, both SoC corrections, % of DP, timing.

Definitions (docs/eval.md):

- `fuel_l_per_100km` = fuel_g / (1000 * density_kgpl) / distance_km * 100; `mpg` = 235.215 / L/100 km.
- `fuel_corrected_g` (DP method, exact for this model): fuel_g + F(SoC_0) - F(SoC_N), F the optimal
  fuel of DP with the final SoC pinned, linear in between; `fuel_corrected_equiv_g` (constant
  factor): fuel_g + (SoC_0 - SoC_N) * Q * V_oc / (eta * LHV). Both from
  `hevems_cli.dp.soc_correction.DPReference`, the code training's gap to DP comes from.
- `pct_of_dp` = 100 * DP_corrected / method_corrected (both by the DP method): the method's
  SoC-corrected fuel economy as a percentage of DP's, like the seed's "% of DP"; DP is 100 by
  construction and a controller that burns 5 % more equivalent fuel scores 95.2.
  `pct_of_dp_equiv` is the same ratio with the constant-factor correction.
- `decision_us`: mean wall time of one `policy(k, soc)` call in the rollout (observation building
  and the network included; the powertrain model excluded).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from hevems_cli import metrics
from hevems_cli.dp.soc_correction import DPReference, pct_of_dp
from hevems_cli.model.api import trajectory_figures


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


def engine_bsfc_mean_gpkwh(traj: pd.DataFrame) -> float | None:
    """Fuel per engine energy over the trip (g/kWh): how well the engine's points sit on the map."""
    dt = np.diff(np.append(traj["time_s"].to_numpy(float), np.nan))
    dt[-1] = dt[-2] if len(dt) > 1 else 1.0
    e_kwh = float(np.sum(np.clip(traj["p_engine_w"].to_numpy(float), 0.0, None) * dt)) / 3.6e6
    return float(traj["fuel_g"].sum()) / e_kwh if e_kwh > 0 else None


def score(traj: pd.DataFrame, distance_m: float, fuel_density_kgpl: float, ref: DPReference, *,
          kind: str, decision_us: float | None = None, decision_us_p99: float | None = None,
          train_wall_s: float | None = None, episodes: int | None = None) -> dict:
    """The flat figures of one method (pct_of_dp is added by `add_pct_of_dp` once DP is scored)."""
    f = trajectory_figures(traj, distance_m, fuel_density_kgpl)
    dist_km = f["distance_km"]
    corrected = ref.corrected_dp(f["fuel_g"], f["soc_final"])
    corrected_eq = ref.corrected_equivalence(f["fuel_g"], f["soc_final"])
    l100_corr = metrics.l_per_100km(corrected, dist_km, fuel_density_kgpl)
    return {
        "kind": kind,
        "fuel_g": f["fuel_g"],
        "fuel_l_per_100km": f["fuel_l_per_100km"],
        "mpg": f["mpg"],
        "soc_final": f["soc_final"],
        "fuel_corrected_g": corrected,
        "fuel_corrected_equiv_g": corrected_eq,
        "fuel_corrected_l_per_100km": l100_corr,
        "mpg_corrected": metrics.mpg(l100_corr),
        "soc_outside_curve": not ref.soc_in_range(f["soc_final"]),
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
            m[key] = pct_of_dp(m[corr_key], ref[corr_key])
