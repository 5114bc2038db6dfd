"""What a training run is given: the training cycles, DP's reference on each, the expert actions.

- Cycles: `train.cycles=[A, B, ...]` by name (a `conf/cycle/NAME.yaml`, a shipped standard cycle,
  or a named trip of the catalog), or the `cycle` node when the list is empty.
- Reference: DP (`hevems_cli.dp.solve_cached`, the same cache `hev dp` fills) on each cycle gives
  the fuel the gap is measured against; the SoC correction of a controller's fuel uses DP's
  fuel-final-SoC curve (`hevems_cli.dp.fuel_vs_final_soc`, kept in the DP cache dir) or the
  constant equivalence factor of `hevems_cli.metrics`.
- Expert actions (ddpg_expert): DP's optimal engine power per step (`expert=dp`), or a log's
  engine-power channel (`expert=logged`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from hevems_cli import cycles, metrics
from hevems_cli.cycles import Cycle, load_cycle
from hevems_cli.env.core import TrainingSet
from hevems_cli.errors import HevError, InputError
from hevems_cli.io import sha256_json, write_json_atomic
from hevems_cli.model.api import CycleSteps, prepare_steps
from hevems_cli.model.build import build_powertrain, model_hash


@dataclass
class CycleRef:
    """DP's reference on one training cycle and the SoC correction used for it."""

    name: str
    dp_fuel_g: float  # DP's fuel, corrected to SoC_N = SoC_0 like every other figure
    dp_soc_final: float
    soc_initial: float
    g_per_soc: float  # constant equivalence factor (fallback, and the equivalence mode)
    curve_soc: np.ndarray | None = None  # DP fuel vs final SoC (dp mode)
    curve_fuel_g: np.ndarray | None = None
    dp_trajectory: pd.DataFrame | None = field(default=None, repr=False)

    def corrected(self, fuel_g: float, soc_final: float, soc_start: float | None = None) -> float:
        """Fuel corrected to SoC_N = SoC_0 (an episode that started elsewhere: SoC_N = its start)."""
        s0 = self.soc_initial if soc_start is None else soc_start
        if self.curve_soc is not None and len(self.curve_soc) >= 2:
            return metrics.corrected_fuel_dp(fuel_g, soc_final, s0, self.curve_soc, self.curve_fuel_g)
        return metrics.corrected_fuel_equivalence(fuel_g, soc_final, s0, self.g_per_soc)

    def g_per_soc_dp(self) -> float:
        """Least-squares slope of DP's fuel-final-SoC curve (the constant factor without one)."""
        if self.curve_soc is not None and len(self.curve_soc) >= 2 and np.ptp(self.curve_soc) > 0:
            return float(np.polyfit(self.curve_soc, self.curve_fuel_g, 1)[0])
        return self.g_per_soc

    def soc_in_range(self, soc_final: float, span: float = 0.1) -> bool:
        """Whether the correction interpolates (DP curve) or stays within +-span (equivalence):
        far outside, the correction is an extrapolation and the gap is not trusted."""
        if self.curve_soc is not None and len(self.curve_soc) >= 2:
            return bool(np.min(self.curve_soc) - 1e-9 <= soc_final <= np.max(self.curve_soc) + 1e-9)
        return abs(soc_final - self.soc_initial) <= span + 1e-9

    def gap_pct(self, fuel_g: float, soc_final: float, soc_start: float | None = None) -> float:
        if not np.isfinite(self.dp_fuel_g):
            return float("nan")
        return metrics.gap_to_dp_pct(self.corrected(fuel_g, soc_final, soc_start), self.dp_fuel_g)


@dataclass
class TrainingData:
    pt: object
    data: TrainingSet
    cycles: list[Cycle]
    refs: list[CycleRef]
    expert_w: np.ndarray | None = None  # per step of the concatenated set (NaN: none)
    cycle_hashes: list[str] = field(default_factory=list)


def resolve_cycle(name: str, catalog_dir: str) -> Cycle:
    """A training cycle by name: `hevems_cli.cycles.resolve_cycle` (its docstring gives the order)."""
    return cycles.resolve_cycle(name, catalog_dir)


def training_cycles(cfg) -> list[Cycle]:
    names = list(cfg.train.cycles or [])
    if not names:
        return [load_cycle(cfg.cycle)]
    if len(set(names)) != len(names):
        raise HevError(f"train.cycles: a cycle is listed twice: {names}")
    return [resolve_cycle(n, cfg.train.catalog_dir) for n in names]


def logged_engine_power(cycle: Cycle, channel: str) -> np.ndarray:
    """Per-step engine power from a log's channel: the mean of each step's two samples (the
    trapezoid, like the model's mean speed). Read from the cycle's own file."""
    src = Path(cycle.source) if cycle.source else None
    if src is None or not src.exists():
        raise InputError(f"expert=logged: cycle '{cycle.name}' has no source file to read '{channel}' from")
    try:
        df = pd.read_parquet(src) if src.suffix == ".parquet" else pd.read_csv(src, comment="#")
    except Exception as exc:  # any reader failure: one line naming the file
        raise InputError(f"{src}: cannot read ({type(exc).__name__}: {exc})") from exc
    if channel not in df.columns:
        raise InputError(f"expert=logged: {src} has no '{channel}' channel (columns: {list(df.columns)[:8]})")
    p = df[channel].to_numpy(float)
    if len(p) != len(cycle.time_s):
        raise InputError(f"expert=logged: {src}: '{channel}' has {len(p)} samples, the cycle {len(cycle.time_s)}")
    if not np.all(np.isfinite(p)):
        i = int(np.flatnonzero(~np.isfinite(p))[0])
        raise InputError(f"expert=logged: {src}: '{channel}' is not finite at row {i}")
    return 0.5 * (p[:-1] + p[1:])


def _curve(cfg, pt, cycle: Cycle, steps: CycleSteps) -> tuple[np.ndarray, np.ndarray]:
    """DP's optimal fuel at several final SoCs around SoC_0, cached next to DP's own cache."""
    from hevems_cli.dp import fuel_vs_final_soc

    t = cfg.train
    s0 = float(cfg.problem.soc_initial)
    targets = [round(s0 + x, 6) for x in np.linspace(-t.soc_correction_span, t.soc_correction_span,
                                                     t.soc_correction_points)]
    key = sha256_json({"model": model_hash(cfg.vehicle), "cycle": cycle.content_hash(),
                       "problem": OmegaConf.to_container(OmegaConf.structured(cfg.problem)),
                       "dp": OmegaConf.to_container(OmegaConf.structured(cfg.dp)), "targets": targets})[:20]
    path = Path(cfg.dp.cache_dir) / f"fuel_vs_final_soc-{key}.json"
    if cfg.dp.cache and path.exists():
        d = json.loads(path.read_text())
        return np.asarray(d["soc_final"], float), np.asarray(d["fuel_g"], float)
    df = fuel_vs_final_soc(pt, steps, cfg.problem, cfg.dp, targets, progress=False)
    ok = df[df["feasible"]]
    soc, fuel = ok["soc_final"].to_numpy(float), ok["fuel_g"].to_numpy(float)
    if cfg.dp.cache:
        write_json_atomic(path, {"cycle": cycle.name, "soc_final": soc.tolist(), "fuel_g": fuel.tolist()})
    return soc, fuel


def build_training_data(cfg, need_expert: bool) -> TrainingData:
    """Cycles, DP references and (if `need_expert`) expert actions for a train config."""
    from hevems_cli.dp import solve_cached

    pt = build_powertrain(cfg.vehicle)
    cycles = training_cycles(cfg)
    steps = [prepare_steps(pt, c, cfg.problem.trace_miss) for c in cycles]
    g_per_soc = metrics.vehicle_g_per_soc(cfg.vehicle)
    s0 = float(cfg.problem.soc_initial)
    if cfg.train.soc_correction not in ("dp", "equivalence"):
        raise HevError(f"train.soc_correction: '{cfg.train.soc_correction}' is not one of dp, equivalence")
    if need_expert and cfg.expert.source not in ("dp", "logged"):
        raise HevError(f"expert.source: '{cfg.expert.source}' is not one of dp, logged")
    refs, experts = [], []
    for cycle, st in zip(cycles, steps, strict=True):
        res = solve_cached(cfg.vehicle, cycle, cfg.problem, cfg.dp, cfg.dp.cache_dir)
        ref = CycleRef(cycle.name, float("nan"), float(res.figures["soc_final"]), s0, g_per_soc,
                       dp_trajectory=res.trajectory)
        if cfg.train.soc_correction == "dp":
            ref.curve_soc, ref.curve_fuel_g = _curve(cfg, pt, cycle, st)
        ref.dp_fuel_g = ref.corrected(float(res.figures["fuel_g"]), ref.dp_soc_final)
        refs.append(ref)
        if need_expert:
            if cfg.expert.source == "dp":
                experts.append(np.asarray(res.pe_w, float))
            else:
                experts.append(logged_engine_power(cycle, cfg.expert.channel))
    data = TrainingSet.from_steps(steps)
    expert_w = data.per_step(experts) if need_expert else None
    return TrainingData(pt, data, cycles, refs, expert_w, [c.content_hash() for c in cycles])
