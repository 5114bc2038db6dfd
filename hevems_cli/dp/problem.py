"""The discrete problem DP solves: SoC and engine-power grids, per-step tables, terminal cost.

Everything physical comes from the model: `step_table` gives per (step, action) fuel, battery
power, static feasibility and SoC change (exact for the constant battery, whose SoC rate does not
depend on SoC). The kernels then only add the SoC-dependent parts through the model's own
`battery_step` (regen cap on braking steps, the table battery, the SoC window).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numba import njit

from hevems_cli.configs.dp import DPTerminal
from hevems_cli.errors import HevError
from hevems_cli.model import powertrain
from hevems_cli.model.api import FEASIBILITY_GRID_W, CycleSteps, step_table
from hevems_cli.model.powertrain import Powertrain

TERMINAL_MODES = tuple(m.value for m in DPTerminal)
# tolerance (SoC) of the hard band: grid points carry ~1e-16 rounding, and the exact penalty
# lets the optimum overshoot an edge by at most (cost step between neighbouring actions, < 0.1 g)
# / penalty (1e7 g per unit SoC) = 1e-8; 1e-8 SoC is 0.3 mA*s of an 8.1 Ah battery
BAND_EPS = 1e-8


@dataclass(frozen=True)
class Terminal:
    """phi(SoC_N) of seed Eq. 15: hard band, soft quadratic penalty or free end.

    `cost` is the exact phi (hard: 0 inside the band, +inf outside) used to score a trajectory.
    `grid_value` is the cost-to-go the backward pass starts from. For the hard band it is an exact
    penalty, `penalty_g_per_soc` times the distance to the band, not +inf: with linear
    interpolation a band written as +inf outside loses up to one grid cell per step (any state
    whose transition lands between a finite and an infinite grid point is cut off), so on UDDS the
    band [0.595, 0.605] vanishes during the final 11 braking steps. The penalty is far above the
    marginal value of SoC (about 370 g per unit on UDDS), so the optimum stays inside the band
    whenever the band is reachable; the solver checks the realised SoC_N against the exact band.
    The kink at the edge of the reachable set is carried exactly by the kernels' boundary knots,
    so the size of the penalty does not bias states inside (results at 1e5 and 1e7 agree).
    """

    mode: str
    soc_target: float
    tol: float
    weight_g: float
    penalty_g_per_soc: float = 1.0e7

    def cost(self, soc: np.ndarray | float):
        soc = np.asarray(soc, dtype=float)
        if self.mode == "free":
            return np.zeros_like(soc)
        if self.mode == "soft":
            return self.weight_g * (soc - self.soc_target) ** 2
        return np.where(np.abs(soc - self.soc_target) <= self.tol + BAND_EPS, 0.0, np.inf)

    def grid_value(self, soc: np.ndarray) -> np.ndarray:
        if self.mode != "hard":
            return self.cost(soc)
        below = np.maximum(self.soc_target - self.tol - soc, 0.0)
        above = np.maximum(soc - self.soc_target - self.tol, 0.0)
        dist = np.where(below + above <= BAND_EPS, 0.0, below + above)
        return self.penalty_g_per_soc * dist

    def reach(self, g_lo: float, g_hi: float) -> tuple[float, float]:
        """The SoC interval at N without terminal cost beyond the grid's own (empty: lo > hi)."""
        if self.mode != "hard":
            return g_lo, g_hi
        return max(self.soc_target - self.tol, g_lo), min(self.soc_target + self.tol, g_hi)

    def satisfied(self, soc: float) -> bool:
        return bool(np.isfinite(self.cost(soc)))

    def describe(self) -> str:
        if self.mode == "hard":
            return f"hard |SoC_N - {self.soc_target:g}| <= {self.tol:g}"
        if self.mode == "soft":
            return f"soft {self.weight_g:g} g * (SoC_N - {self.soc_target:g})^2"
        return "free end"


@dataclass
class Grid:
    soc: np.ndarray  # [S], soc[i] = soc0 + i * dsoc
    soc0: float
    dsoc: float
    pe_w: np.ndarray  # [A], ascending, pe_w[0] = 0 (engine off)
    extra_actions: int = 0  # powers added to serve steps the regular grid cannot (build_tables)

    @property
    def s(self) -> int:
        return len(self.soc)

    def bounds(self, pt: Powertrain) -> tuple[float, float]:
        """The SoC range a state can have: the grid within the model's SoC window."""
        return max(float(self.soc[0]), pt.soc_min), min(float(self.soc[-1]), pt.soc_max)

    @property
    def a(self) -> int:
        return len(self.pe_w)


@dataclass
class Tables:
    """Per (step, action) quantities from the model, and the statically feasible actions per step.

    Braking/standstill steps (P_d <= 0) keep only action 0: the model turns the engine off there
    whatever is asked, so every action is the same one.
    """

    fuel_g: np.ndarray  # [N, A]
    pb_w: np.ndarray  # [N, A]
    dsoc: np.ndarray  # [N, A] SoC change (constant battery; SoC-independent)
    braking: np.ndarray  # [N] bool, P_d <= 0
    dt_s: np.ndarray  # [N]
    act_ptr: np.ndarray  # [N + 1] int64, actions of step k: act_idx[act_ptr[k]:act_ptr[k + 1]]
    act_idx: np.ndarray  # int64
    soc_dependent: bool  # table battery: SoC change must be evaluated per SoC
    build_s: float = 0.0

    @property
    def n(self) -> int:
        return len(self.dt_s)

    @property
    def evaluations(self) -> int:
        """(step, action) pairs the kernels visit (statically feasible ones)."""
        return int(self.act_ptr[-1])


def make_grid(pt: Powertrain, dp_cfg) -> Grid:
    """SoC and engine-power grids from the config; bad values are one-line errors."""
    lo, hi, step = float(dp_cfg.soc_min), float(dp_cfg.soc_max), float(dp_cfg.soc_step)
    if not (0.0 <= lo < hi <= 1.0):
        raise HevError(f"dp.soc_min/soc_max: need 0 <= soc_min < soc_max <= 1, got {lo}, {hi}")
    if not step > 0.0:
        raise HevError(f"dp.soc_step: must be > 0, got {step}")
    cells = (hi - lo) / step
    if abs(cells - round(cells)) > 1e-6 * max(1.0, cells):
        raise HevError(f"dp.soc_step={step} does not divide [{lo}, {hi}] into whole cells")
    n_soc = int(round(cells)) + 1
    if n_soc < 2:
        raise HevError(f"dp.soc_step={step}: the SoC grid needs at least 2 points")
    soc = lo + step * np.arange(n_soc)
    pe_max = pt.pe_max_w if dp_cfg.pe_max_w is None else min(float(dp_cfg.pe_max_w), pt.pe_max_w)
    pe_step = float(dp_cfg.pe_step_w)
    if not pe_step > 0.0:
        raise HevError(f"dp.pe_step_w: must be > 0, got {pe_step}")
    if not pe_max > 0.0:
        raise HevError(f"dp.pe_max_w: must be > 0, got {dp_cfg.pe_max_w}")
    n_pe = int(math.floor(pe_max / pe_step + 1e-9)) + 1
    pe = np.minimum(pe_step * np.arange(n_pe), pe_max)
    if pe[-1] < pe_max - 1e-6:  # the engine maximum is always an action, as in project_action
        pe = np.append(pe, pe_max)
    return Grid(soc=soc, soc0=lo, dsoc=step, pe_w=pe)


def make_terminal(dp_cfg, problem) -> Terminal:
    mode = str(dp_cfg.terminal)
    if mode not in TERMINAL_MODES:  # a library caller's string (a Hydra config is typed already)
        raise HevError(f"dp.terminal: '{mode}' is not one of {', '.join(TERMINAL_MODES)}")
    target = problem.soc_initial if dp_cfg.terminal_soc is None else float(dp_cfg.terminal_soc)
    if mode == "hard" and not dp_cfg.terminal_tol >= 0.0:
        raise HevError(f"dp.terminal_tol: must be >= 0, got {dp_cfg.terminal_tol}")
    if mode == "soft" and not dp_cfg.terminal_weight_g >= 0.0:
        raise HevError(f"dp.terminal_weight_g: must be >= 0, got {dp_cfg.terminal_weight_g}")
    penalty = float(dp_cfg.terminal_penalty_g_per_soc)
    if mode == "hard" and not penalty > 0.0:
        raise HevError(f"dp.terminal_penalty_g_per_soc: must be > 0, got {penalty}")
    return Terminal(mode, float(target), float(dp_cfg.terminal_tol), float(dp_cfg.terminal_weight_g), penalty)


def check_problem(pt: Powertrain, grid: Grid, problem) -> None:
    s0 = float(problem.soc_initial)
    if not (grid.soc[0] - 1e-12 <= s0 <= grid.soc[-1] + 1e-12):
        raise HevError(f"problem.soc_initial={s0} lies outside the DP SoC grid [{grid.soc[0]}, {grid.soc[-1]}]")
    if not (pt.soc_min <= s0 <= pt.soc_max):
        raise HevError(f"problem.soc_initial={s0} lies outside the SoC window [{pt.soc_min}, {pt.soc_max}]")
    if not problem.delta >= 0.0:
        raise HevError(f"problem.delta: must be >= 0, got {problem.delta}")


@njit(cache=True)
def _static_ok(pt, vbar, force, pd_, pe_grid):
    """Machine and battery-power limits only (no SoC): the table battery's feasibility base."""
    n = vbar.shape[0]
    a = pe_grid.shape[0]
    ok = np.zeros((n, a), dtype=np.bool_)
    out = np.zeros(powertrain.SPLIT_FIELDS)
    for k in range(n):
        for j in range(a):
            powertrain.power_split(pt, vbar[k], force[k], pd_[k], pe_grid[j], out)
            ok[k, j] = out[powertrain.OK] > 0.5
    return ok


def _table(pt: Powertrain, steps: CycleSteps, pe_w: np.ndarray):
    fuel, pb, ok, dsoc = step_table(pt, steps, pe_w)
    if pt.battery_table:
        # step_table's feasibility includes V_oc^2 >= 4 r P_b at a probe SoC; with V_oc(SoC), R(SoC)
        # that depends on SoC, so keep the static limits only and let battery_step decide per SoC
        ok = _static_ok(pt, steps.vbar_mps, steps.force_n, steps.p_demand_w, pe_w)
    ok = ok.copy()
    ok[steps.p_demand_w <= 0.0, 1:] = False  # braking: every action is engine-off there, keep one
    return fuel, pb, ok, dsoc


def _extra_actions(pt: Powertrain, steps: CycleSteps, ks: np.ndarray) -> np.ndarray:
    """Engine powers on the model's feasibility grid that serve the steps `ks`."""
    fine = np.arange(0.0, pt.pe_max_w + 1e-9, FEASIBILITY_GRID_W)
    ok = _static_ok(pt, steps.vbar_mps[ks], steps.force_n[ks], steps.p_demand_w[ks], fine)
    return fine[ok.any(axis=0)]


def build_tables(pt: Powertrain, steps: CycleSteps, grid: Grid) -> tuple[Grid, Tables]:
    """(grid, tables). Steps the action grid cannot serve (feasible only on the model's finer
    feasibility grid, e.g. a trace-miss step clipped to what is deliverable) add the powers that
    serve them to the action grid, so DP follows the same demand as every other controller."""
    t0 = time.perf_counter()
    fuel, pb, ok, dsoc = _table(pt, steps, grid.pe_w)
    empty = np.flatnonzero(ok.sum(axis=1) == 0)
    if len(empty):
        extra = _extra_actions(pt, steps, empty)
        if len(extra):
            grid = Grid(soc=grid.soc, soc0=grid.soc0, dsoc=grid.dsoc, pe_w=np.union1d(grid.pe_w, extra),
                        extra_actions=int(len(np.setdiff1d(extra, grid.pe_w))))
            fuel, pb, ok, dsoc = _table(pt, steps, grid.pe_w)
            empty = np.flatnonzero(ok.sum(axis=1) == 0)
    if len(empty):
        k = int(empty[0])
        raise HevError(
            f"cycle '{steps.name}': at {len(empty)} step(s) (first t={steps.time_s[k]:.0f} s, demand "
            f"{steps.p_demand_w[k] / 1000:.1f} kW) no engine power is feasible"
        )
    act_ptr = np.zeros(steps.n + 1, dtype=np.int64)
    np.cumsum(ok.sum(axis=1), out=act_ptr[1:])
    act_idx = np.nonzero(ok)[1].astype(np.int64)  # row-major: grouped by step, ascending power
    return grid, Tables(
        fuel_g=np.ascontiguousarray(fuel), pb_w=np.ascontiguousarray(pb), dsoc=np.ascontiguousarray(dsoc),
        braking=np.ascontiguousarray(steps.p_demand_w <= 0.0), dt_s=np.ascontiguousarray(steps.dt_s, dtype=float),
        act_ptr=act_ptr, act_idx=act_idx, soc_dependent=bool(pt.battery_table),
        build_s=time.perf_counter() - t0,
    )
