"""`solve`: grids -> model tables -> backward recursion -> forward pass -> model trajectory.

The reported trajectory is `model.api.evaluate_actions` applied to the DP's engine-power sequence,
so its fuel, SoC and cost are exactly what the model gives for those actions (the forward pass is
checked against it). `fuel_vs_final_soc` re-runs the recursion with SoC_N pinned at several values
on the same tables (the exact SoC correction used by evaluation).
"""

from __future__ import annotations

import functools
import os
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numba
import numpy as np
from tqdm import tqdm

from hevems_cli.configs.dp import DPKernel
from hevems_cli.dp.kernel import JKL, JKU, KL, KNOT_EPS, KU, backward_numba, forward_numba, interp_ctg
from hevems_cli.dp.problem import Grid, Terminal, build_tables, check_problem, make_grid, make_terminal
from hevems_cli.dp.reference import backward_numpy
from hevems_cli.errors import HevError
from hevems_cli.model.api import CycleSteps, column_sum, evaluate_actions_columns, trajectory_figures
from hevems_cli.model.powertrain import Powertrain

if TYPE_CHECKING:  # `DPResult.trajectory` builds its DataFrame on first use: `hev dp` never imports pandas
    import pandas as pd

KERNELS = tuple(k.value for k in DPKernel)
DEFAULT_FUEL_DENSITY_KGPL = 0.74
PROGRESS_UPDATES = 40  # the backward pass reports this many times (one numba call per chunk)


def show_progress(configured: bool) -> bool:
    """A bar when the config asks for one and HEV_NO_PROGRESS is unset (as every other bar)."""
    return bool(configured) and not os.environ.get("HEV_NO_PROGRESS")


@dataclass
class DPResult:
    """The DP optimum on one cycle (ARCHITECTURE.md: trajectory, pe_w, soc, figures, cost_total, kernel_s).

    `columns` is the trajectory as {TRAJECTORY_COLUMNS name: array} (model.api.evaluate_actions_columns);
    `trajectory` the same as a DataFrame, made on first use (pandas costs ~0.3 s CPU to import, which
    `hev dp` saves by writing `columns`)."""

    columns: dict  # TRAJECTORY_COLUMNS -> 1-D array
    pe_w: np.ndarray  # [N] optimal engine power per step
    soc: np.ndarray  # [N + 1]
    figures: dict  # model.api.trajectory_figures
    cost_total: float  # running cost (seed Eq. 10) + terminal cost phi(SoC_N)
    kernel_s: float  # backward + forward, JIT excluded
    backward_s: float = 0.0
    forward_s: float = 0.0
    tables_s: float = 0.0
    cost_to_go_s: float = float("nan")  # J_0(SoC_0) the backward pass predicted (interpolated model)
    terminal_cost: float = 0.0
    terminal: str = ""
    soc_points: int = 0
    action_points: int = 0
    steps: int = 0
    evaluations: int = 0  # N * S * A on the full grid
    evaluations_feasible: int = 0  # (step, action) pairs statically feasible, times S
    extra_actions: int = 0  # powers added to the action grid for steps it could not serve
    forward_fallbacks: int = 0
    trace_misses: int = 0
    kernel: str = "numba"
    cache_hit: bool = False
    cache_key: str | None = None
    value: np.ndarray | None = field(default=None, repr=False)  # J [N + 1, S] when asked for
    knots: np.ndarray | None = field(default=None, repr=False)  # [N + 1, 4] boundary knots, with value

    @functools.cached_property
    def trajectory(self) -> pd.DataFrame:
        import pandas as pd  # lazy: see the class docstring

        return pd.DataFrame(self.columns)

    def summary(self) -> dict:
        """The flat figures `hev dp` writes to summary.json."""
        return {
            **{k: v for k, v in self.figures.items() if k != "cost_total"},
            "cost_total": self.cost_total,
            "cost_running": column_sum(self.columns["cost"]),
            "terminal_cost": self.terminal_cost,
            "cost_to_go_predicted": self.cost_to_go_s,
            "terminal": self.terminal,
            "steps": self.steps,
            "soc_points": self.soc_points,
            "action_points": self.action_points,
            "evaluations": self.evaluations,
            "evaluations_feasible": self.evaluations_feasible,
            "extra_actions": self.extra_actions,
            "kernel": self.kernel,
            "kernel_s": self.kernel_s,
            "backward_s": self.backward_s,
            "forward_s": self.forward_s,
            "tables_s": self.tables_s,
            "forward_fallbacks": self.forward_fallbacks,
            "trace_misses": self.trace_misses,
            "cache_hit": self.cache_hit,
        }


class Solver:
    """Grid and model tables of one (vehicle, cycle, problem, grid); solves any terminal condition."""

    def __init__(self, pt: Powertrain, steps: CycleSteps, problem, dp_cfg, progress: bool | None = None):
        kernel = str(dp_cfg.kernel)
        if kernel not in KERNELS:  # a library caller's string (a Hydra config is typed already)
            raise HevError(f"dp.kernel: '{kernel}' is not one of {', '.join(KERNELS)}")
        self.pt, self.steps, self.problem, self.dp_cfg, self.kernel = pt, steps, problem, dp_cfg, kernel
        self.progress = show_progress(dp_cfg.progress if progress is None else progress)
        self.grid: Grid = make_grid(pt, dp_cfg)
        check_problem(pt, self.grid, problem)
        self.grid, self.tables = build_tables(pt, steps, self.grid)
        self._warm = False

    # ---------------------------------------------------------------- backward
    def _terminal_stage(self, terminal: Terminal):
        """J_N on the grid, the interval at N and its knots (the hard band's edges)."""
        g = self.grid
        g_lo, g_hi = g.bounds(self.pt)
        lo, hi = terminal.reach(g_lo, g_hi)
        knots = np.full(4, np.nan)
        if lo <= hi:
            if lo > g_lo + KNOT_EPS:
                knots[KL], knots[JKL] = lo, float(terminal.grid_value(np.array([lo]))[0])
            if hi < g_hi - KNOT_EPS:
                knots[KU], knots[JKU] = hi, float(terminal.grid_value(np.array([hi]))[0])
        return terminal.grid_value(g.soc), (lo, hi), knots

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the kernels on a one-step slice of these tables."""
        if self._warm or self.kernel != "numba":
            return
        g, t, p = self.grid, self.tables, self.problem
        g_lo, g_hi = g.bounds(self.pt)
        k = t.n - 1
        jw = np.zeros((2, g.s))
        reach = np.array([[g_lo, g_hi], [g_lo, g_hi]])
        knots = np.full((2, 4), np.nan)
        ptr = t.act_ptr[k:k + 2] - t.act_ptr[k]
        idx = t.act_idx[t.act_ptr[k]:t.act_ptr[k + 1]].copy()
        backward_numba(self.pt, jw, reach, knots, 1, 0, g.soc, g.soc0, g.dsoc, g_lo, g_hi, t.fuel_g[k:],
                       t.pb_w[k:], t.dsoc[k:], t.dt_s[k:], t.braking[k:], ptr, idx, float(p.soc_ref),
                       float(p.delta), t.soc_dependent, numba.get_num_threads())
        forward_numba(self.pt, jw, knots, float(g.soc[g.s // 2]), g.soc0, g.dsoc, t.fuel_g[k:], t.pb_w[k:],
                      t.dsoc[k:], t.dt_s[k:], t.braking[k:], ptr, idx, float(p.soc_ref), float(p.delta),
                      t.soc_dependent)
        self._warm = True

    def backward(self, terminal: Terminal) -> tuple[np.ndarray, np.ndarray]:
        """(J [N + 1, S], knots [N + 1, 4]) for a terminal condition."""
        g, t, p = self.grid, self.tables, self.problem
        j_n, reach_n, knots_n = self._terminal_stage(terminal)
        if self.kernel == "numpy":
            return backward_numpy(self.pt, g, t, j_n, reach_n, knots_n, float(p.soc_ref), float(p.delta),
                                  self.progress)
        g_lo, g_hi = g.bounds(self.pt)
        J = np.empty((t.n + 1, g.s))
        J[t.n] = j_n
        reach = np.zeros((t.n + 1, 2))
        reach[t.n] = reach_n
        knots = np.full((t.n + 1, 4), np.nan)
        knots[t.n] = knots_n
        chunk = max(1, -(-t.n // PROGRESS_UPDATES))
        nblocks = numba.get_num_threads()
        with tqdm(total=t.n, desc="DP backward", unit="step", disable=not self.progress, leave=False) as bar:
            k_hi = t.n
            while k_hi > 0:
                k_lo = max(0, k_hi - chunk)
                backward_numba(self.pt, J, reach, knots, k_hi, k_lo, g.soc, g.soc0, g.dsoc, g_lo, g_hi, t.fuel_g,
                               t.pb_w, t.dsoc, t.dt_s, t.braking, t.act_ptr, t.act_idx, float(p.soc_ref),
                               float(p.delta), t.soc_dependent, nblocks)
                bar.update(k_hi - k_lo)
                k_hi = k_lo
        return J, knots

    # ---------------------------------------------------------------- whole solve
    def solve(self, terminal: Terminal, keep_value: bool = False,
              fuel_density_kgpl: float = DEFAULT_FUEL_DENSITY_KGPL) -> DPResult:
        g, t, p, pt = self.grid, self.tables, self.problem, self.pt
        self.warm_up()
        soc0 = float(p.soc_initial)
        t0 = time.perf_counter()
        J, knots = self.backward(terminal)
        t1 = time.perf_counter()
        jsel, socs, fallbacks = forward_numba(pt, J, knots, soc0, g.soc0, g.dsoc, t.fuel_g, t.pb_w, t.dsoc, t.dt_s,
                                              t.braking, t.act_ptr, t.act_idx, float(p.soc_ref),
                                              float(p.delta), t.soc_dependent)
        t2 = time.perf_counter()
        j0 = float(interp_ctg(J[0], g.soc0, g.dsoc, soc0, *knots[0]))
        if not np.isfinite(j0) or not terminal.satisfied(socs[-1]):
            raise HevError(
                f"cycle '{self.steps.name}': no engine-power sequence on the DP grid reaches the terminal "
                f"condition ({terminal.describe()}) from SoC_0={soc0:g} (best reaches SoC_N={socs[-1]:.4f}); "
                "relax dp.terminal/dp.terminal_tol or refine the grids"
            )
        pe = g.pe_w[jsel]
        traj = evaluate_actions_columns(pt, self.steps, pe, soc0, float(p.soc_ref), float(p.delta))
        model_soc = np.concatenate([[soc0], traj["soc_next"]])
        if not np.allclose(model_soc, socs, rtol=0.0, atol=1e-12) or not traj["feasible"].all():
            # the forward pass and the model disagree: a bug, never a user error
            raise RuntimeError("DP forward pass and model.api.evaluate_actions disagree on the trajectory")
        figures = trajectory_figures(traj, self.steps.distance_m, fuel_density_kgpl)
        phi = float(terminal.cost(model_soc[-1]))
        n, s, a = t.n, g.s, g.a
        return DPResult(
            columns=traj, pe_w=traj["p_engine_w"], soc=model_soc, figures=figures,
            cost_total=column_sum(traj["cost"]) + phi, kernel_s=t2 - t0, backward_s=t1 - t0,
            forward_s=t2 - t1, tables_s=t.build_s, cost_to_go_s=j0, terminal_cost=phi,
            terminal=terminal.describe(), soc_points=s, action_points=a, steps=n, evaluations=n * s * a,
            evaluations_feasible=t.evaluations * s, extra_actions=g.extra_actions, forward_fallbacks=int(fallbacks),
            trace_misses=self.steps.trace_misses, kernel=self.kernel, value=J if keep_value else None,
            knots=knots if keep_value else None,
        )


def solve(pt: Powertrain, steps: CycleSteps, problem, dp_cfg, *, keep_value: bool = False,
          fuel_density_kgpl: float = DEFAULT_FUEL_DENSITY_KGPL, progress: bool | None = None) -> DPResult:
    """The DP optimum of `problem` on `steps` with the grids and terminal condition of `dp_cfg`."""
    solver = Solver(pt, steps, problem, dp_cfg, progress)
    return solver.solve(make_terminal(dp_cfg, problem), keep_value, fuel_density_kgpl)


def fuel_vs_final_soc(pt: Powertrain, steps: CycleSteps, problem, dp_cfg, soc_finals, *,
                      tol: float | None = None, fuel_density_kgpl: float = DEFAULT_FUEL_DENSITY_KGPL,
                      progress: bool | None = None) -> pd.DataFrame:
    """Optimal fuel with SoC_N pinned to each of `soc_finals` (band +- tol, default dp.tradeoff_tol).

    One row per target: soc_target, soc_final (what the trajectory reaches), fuel_g,
    fuel_l_per_100km, cost_total, kernel_s, feasible (False: no sequence reaches the band; NaN fuel).
    """
    solver = Solver(pt, steps, problem, dp_cfg, progress=False)
    band = float(dp_cfg.tradeoff_tol if tol is None else tol)
    if not band > 0.0:
        raise HevError(f"dp.tradeoff_tol: must be > 0, got {band}")
    targets = [float(x) for x in soc_finals]
    show = show_progress(dp_cfg.progress if progress is None else progress)
    rows = []
    for target in tqdm(targets, desc="DP fuel vs final SoC", unit="target", disable=not show, leave=False):
        terminal = replace(make_terminal(dp_cfg, problem), mode="hard", soc_target=target, tol=band)
        try:
            r = solver.solve(terminal, fuel_density_kgpl=fuel_density_kgpl)
        except HevError:
            rows.append({"soc_target": target, "soc_final": np.nan, "fuel_g": np.nan,
                         "fuel_l_per_100km": np.nan, "cost_total": np.nan, "kernel_s": np.nan, "feasible": False})
            continue
        rows.append({"soc_target": target, "soc_final": r.figures["soc_final"], "fuel_g": r.figures["fuel_g"],
                     "fuel_l_per_100km": r.figures["fuel_l_per_100km"], "cost_total": r.cost_total,
                     "kernel_s": r.kernel_s, "feasible": True})
    import pandas as pd  # lazy: see DPResult

    return pd.DataFrame(rows)

