"""DP's reference on a cycle and the SoC correction of any controller's fuel against it: the one
owner of both, used by training (the gap to DP), evaluation (% of DP), reports and `hev dp`.

Controllers end a cycle at different SoC; fuel is only comparable at the same final SoC. Two
corrections bring a fuel figure to the charge-sustaining equivalent (SoC_N = SoC_0):

- `dp` (exact for this model): DP's optimal fuel as a function of the final SoC, F(s), from
  `hevems_cli.dp.fuel_vs_final_soc` (DP with SoC_N pinned at several values, cached on disk next
  to DP's own cache). The correction is F(SoC_0) - F(SoC_N), the extra fuel the optimal controller
  needs to end at SoC_0 instead of SoC_N; F is piecewise linear between the solved points and
  extrapolated linearly from the end segments outside them.
- `equivalence` (model-free): the battery energy difference (SoC_0 - SoC_N) * Q * V_oc valued at a
  constant engine-to-battery efficiency eta (default 0.30) and the fuel's LHV. Prius defaults:
  8.1 Ah * 3600 * 200 V / (0.30 * 42.6 kJ/g) = 456 g per unit SoC.

The slope of F at SoC_0 (DP's marginal fuel per unit of charge, g/SoC) is the central difference
across the solved point at SoC_0 (between its two neighbours), not a least-squares line through
all points. The slope stands for what a small SoC deviation around SoC_0 costs (the reward
shaping's equivalence factor, the report's "DP's curve says N g/SoC"). A line fitted over the
whole curve mixes in F's curvature far from SoC_0 and changes with how wide the curve was sampled
(evaluation samples it asymmetrically, over every method's final SoC); the central difference uses
only DP's solutions next to SoC_0, is second-order accurate there for the evenly spaced targets
that training, evaluation and `hev dp` solve, and is the mean of the two slopes the
piecewise-linear correction applies just below and just above SoC_0.

Gap and % of DP are two views of the same pair of corrected fuels c (a method) and d (DP):
gap = 100 * (c - d) / d (training), pct = 100 * d / c (evaluation), so pct = 100 / (1 + gap/100).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hevems_cli.cycles import Cycle
from hevems_cli.dp.cache import cache_key
from hevems_cli.dp.solver import DPResult, fuel_vs_final_soc
from hevems_cli.errors import HevError
from hevems_cli.io import write_json_atomic
from hevems_cli.model.api import CycleSteps
from hevems_cli.model.powertrain import Powertrain

if TYPE_CHECKING:  # imported where a table is built: `hev dp` runs without pandas (~0.3 s CPU)
    import pandas as pd

METHODS = ("dp", "equivalence")
DEFAULT_ETA = 0.30  # engine-to-battery conversion efficiency of the equivalence method
SOC_EPS = 1e-9  # a final SoC this close to the curve's end still interpolates
CURVE_CACHE_FORMAT = 1


# ---------------------------------------------------------------------- equivalence method
def equivalence_g_per_soc(capacity_ah: float, voc_v: float, lhv_jpg: float, eta: float = DEFAULT_ETA) -> float:
    """Fuel grams worth one unit of SoC at a constant conversion efficiency."""
    return capacity_ah * 3600.0 * voc_v / (eta * lhv_jpg)


def vehicle_g_per_soc(vehicle_cfg, eta: float = DEFAULT_ETA) -> float:
    """The constant equivalence factor of a vehicle config (nominal V_oc for the table battery)."""
    return equivalence_g_per_soc(vehicle_cfg.battery_capacity_ah, vehicle_cfg.battery_voc_v,
                                 vehicle_cfg.fuel_lhv_jpg, eta)


def corrected_fuel_equivalence(fuel_g: float, soc_final: float, soc_initial: float, g_per_soc: float) -> float:
    return fuel_g + (soc_initial - soc_final) * g_per_soc


# ---------------------------------------------------------------------- gap and % of DP
def gap_to_dp_pct(fuel_corrected_g: float, dp_fuel_g: float) -> float:
    """How much more SoC-corrected fuel than DP, % of DP's (training's gap; 0 for DP itself)."""
    return 100.0 * (fuel_corrected_g - dp_fuel_g) / dp_fuel_g


def pct_of_dp(fuel_corrected_g: float, dp_fuel_g: float) -> float | None:
    """The seed's "% of DP": 100 * DP's corrected fuel / the method's (None for no fuel)."""
    return 100.0 * dp_fuel_g / fuel_corrected_g if fuel_corrected_g > 0 else None


# ---------------------------------------------------------------------- DP's curve
@dataclass(frozen=True)
class FuelSocCurve:
    """F(s): DP's optimal fuel with the final SoC pinned at s (finite points, sorted, at least two)."""

    soc_final: np.ndarray
    fuel_g: np.ndarray

    @classmethod
    def from_points(cls, soc_final, fuel_g) -> FuelSocCurve:
        """Drops non-finite points (targets DP could not reach) and sorts by SoC."""
        s, f = np.asarray(soc_final, float), np.asarray(fuel_g, float)
        keep = np.isfinite(s) & np.isfinite(f)
        order = np.argsort(s[keep])
        s, f = s[keep][order], f[keep][order]
        if len(s) < 2 or np.ptp(s) <= 0.0:
            raise HevError("SoC correction: DP's fuel-final-SoC curve has fewer than two feasible points")
        return cls(s, f)

    @classmethod
    def from_table(cls, df: pd.DataFrame) -> FuelSocCurve:
        """From the table `fuel_vs_final_soc` returns (its feasible rows)."""
        ok = df[df["feasible"].astype(bool)] if "feasible" in df.columns else df
        return cls.from_points(ok["soc_final"].to_numpy(float), ok["fuel_g"].to_numpy(float))

    def fuel_at(self, soc: float) -> float:
        """F(soc), linear between points, extrapolated from the end segments outside them."""
        s, f = self.soc_final, self.fuel_g
        if soc < s[0]:
            return float(f[0] + (soc - s[0]) * (f[1] - f[0]) / (s[1] - s[0]))
        if soc > s[-1]:
            return float(f[-1] + (soc - s[-1]) * (f[-1] - f[-2]) / (s[-1] - s[-2]))
        return float(np.interp(soc, s, f))

    def slope_at(self, soc: float) -> float:
        """dF/ds near `soc` (g per unit SoC): the central difference across the solved point
        nearest `soc`, (F(s[i+1]) - F(s[i-1])) / (s[i+1] - s[i-1]), one-sided at the curve's ends.
        The nearest point rather than `soc` itself, because a pinned solution ends anywhere in its
        band (+- dp.tradeoff_tol) around its target. Why not a fit: the module docstring."""
        s, f = self.soc_final, self.fuel_g
        i = int(np.argmin(np.abs(s - soc)))
        lo, hi = max(i - 1, 0), min(i + 1, len(s) - 1)
        return float((f[hi] - f[lo]) / (s[hi] - s[lo]))

    def covers(self, soc: float) -> bool:
        """Whether the correction at `soc` interpolates (rather than extrapolates)."""
        return bool(self.soc_final[0] - SOC_EPS <= soc <= self.soc_final[-1] + SOC_EPS)

    def correction_g(self, soc_final: float, soc_initial: float) -> float:
        """F(SoC_0) - F(SoC_N): the fuel to add to a trajectory ending at SoC_N."""
        return self.fuel_at(soc_initial) - self.fuel_at(soc_final)


def tradeoff_slope(df: pd.DataFrame, soc: float | None = None) -> float:
    """dF/ds of a `fuel_vs_final_soc` table at `soc` (default: the middle target, SoC_0 for
    symmetric offsets), g per unit SoC; NaN with fewer than two feasible points."""
    try:
        curve = FuelSocCurve.from_table(df)
    except HevError:
        return float("nan")
    at = float(np.median(df["soc_target"])) if soc is None else float(soc)
    return curve.slope_at(at)


def fuel_at_final_soc(df: pd.DataFrame, soc_final: float) -> float:
    """F(soc_final) of a `fuel_vs_final_soc` table (NaN with fewer than two feasible points)."""
    try:
        return FuelSocCurve.from_table(df).fuel_at(float(soc_final))
    except HevError:
        return float("nan")


def _curve_cache_path(cache_dir, vehicle_cfg, cycle: Cycle, problem, dp_cfg, targets: list[float],
                      tol: float) -> Path:
    content = {"format": CURVE_CACHE_FORMAT, "dp": cache_key(vehicle_cfg, cycle, problem, dp_cfg),
               "targets": targets, "tol": tol}
    key = hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:24]
    return Path(cache_dir) / f"fuel_vs_final_soc-{key}.json"


def _read_table(path: Path) -> pd.DataFrame | None:
    try:
        columns = json.loads(path.read_text())["table"]
        import pandas as pd  # lazy: see TYPE_CHECKING above

        df = pd.DataFrame(columns)
        df["feasible"] = df["feasible"].astype(bool)
        return df.astype({c: float for c in df.columns if c != "feasible"})
    except (OSError, ValueError, KeyError, TypeError):  # missing or damaged entry: recompute it
        return None


def fuel_soc_table(pt: Powertrain, steps: CycleSteps, vehicle_cfg, cycle: Cycle, problem, dp_cfg,
                   soc_finals) -> pd.DataFrame:
    """`fuel_vs_final_soc` at `soc_finals` through the one on-disk cache (`dp_cfg.cache_dir`,
    keyed by DP's own cache key, the targets and the band; read and written when `dp_cfg.cache`)."""
    targets = [round(float(x), 9) for x in soc_finals]
    tol = float(dp_cfg.tradeoff_tol)
    path = _curve_cache_path(dp_cfg.cache_dir, vehicle_cfg, cycle, problem, dp_cfg, targets, tol)
    if dp_cfg.cache and path.exists():
        hit = _read_table(path)
        if hit is not None:
            return hit
    df = fuel_vs_final_soc(pt, steps, problem, dp_cfg, targets, tol=tol,
                           fuel_density_kgpl=float(vehicle_cfg.fuel_density_kgpl), progress=False)
    if dp_cfg.cache:
        write_json_atomic(path, {"cycle": cycle.name, "targets": targets,
                                 "table": {c: df[c].tolist() for c in df.columns}})
    return df


# ---------------------------------------------------------------------- the reference
@dataclass
class DPReference:
    """DP's reference on one cycle and the SoC correction measured against it.

    `corrected`/`gap_pct` use DP's curve when there is one (the `dp` method), else the constant
    factor `g_per_soc` (the `equivalence` method); `corrected_dp`/`corrected_equivalence` name the
    method. An episode that started at another SoC is corrected to its own start."""

    name: str  # the cycle
    dp_fuel_g: float  # DP's fuel corrected to SoC_N = SoC_0 like every other figure
    dp_soc_final: float
    soc_initial: float
    g_per_soc: float  # constant equivalence factor (the equivalence method, and the fallback)
    curve: FuelSocCurve | None = None  # DP fuel vs final SoC (the dp method)
    dp_trajectory: pd.DataFrame | None = field(default=None, repr=False)
    dp_raw_fuel_g: float = float("nan")  # DP's fuel as driven, ending at dp_soc_final

    @classmethod
    def from_dp(cls, name: str, dp: DPResult, soc_initial: float, g_per_soc: float,
                curve: FuelSocCurve | None = None) -> DPReference:
        """The reference of a DP solution: its own fuel corrected like every controller's."""
        ref = cls(name, float("nan"), float(dp.figures["soc_final"]), float(soc_initial), float(g_per_soc),
                  curve, dp.trajectory, float(dp.figures["fuel_g"]))
        ref.dp_fuel_g = ref.corrected(ref.dp_raw_fuel_g, ref.dp_soc_final)
        return ref

    @property
    def method(self) -> str:
        return "dp" if self.curve is not None else "equivalence"

    def _start(self, soc_initial: float | None) -> float:
        return self.soc_initial if soc_initial is None else float(soc_initial)

    def corrected_dp(self, fuel_g: float, soc_final: float, soc_initial: float | None = None) -> float:
        if self.curve is None:
            raise HevError(f"cycle '{self.name}': no DP fuel-final-SoC curve to correct with")
        return float(fuel_g) + self.curve.correction_g(soc_final, self._start(soc_initial))

    def corrected_equivalence(self, fuel_g: float, soc_final: float, soc_initial: float | None = None) -> float:
        return corrected_fuel_equivalence(fuel_g, soc_final, self._start(soc_initial), self.g_per_soc)

    def corrected(self, fuel_g: float, soc_final: float, soc_initial: float | None = None) -> float:
        """Fuel corrected to SoC_N = SoC_0 (or to the episode's own start `soc_initial`)."""
        if self.curve is not None:
            return self.corrected_dp(fuel_g, soc_final, soc_initial)
        return self.corrected_equivalence(fuel_g, soc_final, soc_initial)

    def gap_pct(self, fuel_g: float, soc_final: float, soc_initial: float | None = None) -> float:
        if not np.isfinite(self.dp_fuel_g):
            return float("nan")
        return gap_to_dp_pct(self.corrected(fuel_g, soc_final, soc_initial), self.dp_fuel_g)

    def g_per_soc_dp(self) -> float:
        """DP's marginal fuel per unit SoC at SoC_0 (the constant factor without a curve)."""
        return self.curve.slope_at(self.soc_initial) if self.curve is not None else self.g_per_soc

    def soc_in_range(self, soc_final: float, span: float = 0.1) -> bool:
        """Whether the correction interpolates (DP curve) or stays within +-span (equivalence):
        far outside, the correction is an extrapolation and the gap is not trusted."""
        if self.curve is not None:
            return self.curve.covers(soc_final)
        return abs(soc_final - self.soc_initial) <= span + SOC_EPS
