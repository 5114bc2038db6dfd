"""Value iteration of the shortest-path SDP to a residual, with progress and an ETA.

`solve(pt, model, problem, sdp_cfg) -> SDPResult`: the converged cost-to-go J [W, S], the expected
cost-to-go after a step EJ [W, S] (what the causal controller re-minimises against), the policy
table (engine power per (driving state, SoC)), the residual max |J' - J| at the last sweep, and
`error_bound_g`, the width of the bounds on J* of `_iterate` (every J within it of J*).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from hevems_cli.dp.problem import Grid
from hevems_cli.dp.solver import show_progress
from hevems_cli.errors import HevError
from hevems_cli.model.powertrain import Powertrain
from hevems_cli.sdp.driver_model import DriverModel
from hevems_cli.sdp.kernel import sweep_numba, sweep_numpy
from hevems_cli.sdp.problem import KeyOffTerminal, build_state_tables, make_keyoff, sdp_grid

KERNELS = ("numba", "numpy")


@dataclass
class SDPResult:
    J: np.ndarray  # [W, S] cost-to-go before a step in state w at SoC grid point i
    EJ: np.ndarray  # [W, S] expected cost-to-go after a step in w (the trip goes on), at SoC s'
    policy_w: np.ndarray  # [W, S] engine power W of the minimiser (NaN: no feasible action)
    p_end: np.ndarray  # [W]
    grid: Grid
    keyoff: KeyOffTerminal
    iterations: int
    residual_g: float
    error_bound_g: float
    expected_steps_max: float
    converged: bool
    kernel: str
    kernel_s: float
    tables_s: float = 0.0
    soc_ref: float = 0.6
    delta: float = 0.0
    history: list = field(default_factory=list, repr=False)  # (iteration, residual) every progress update

    def summary(self) -> dict:
        return {"iterations": self.iterations, "residual_g": self.residual_g, "error_bound_g": self.error_bound_g,
                "expected_steps_max": self.expected_steps_max, "converged": self.converged, "kernel": self.kernel,
                "kernel_s": self.kernel_s, "tables_s": self.tables_s, "states": int(self.J.shape[0]),
                "soc_points": int(self.J.shape[1]), "action_points": int(self.grid.a),
                "keyoff": self.keyoff.describe()}


def expected_steps(model: DriverModel) -> np.ndarray:
    """Expected number of steps to key-off from each state: (I - (1 - p_end) P) T = 1."""
    M = (1.0 - model.p_end)[:, None] * model.P
    try:
        T = np.linalg.solve(np.eye(model.n) - M, np.ones(model.n))
    except np.linalg.LinAlgError as exc:
        raise HevError("sdp: the driver chain has states that never reach key-off") from exc
    if not np.all(np.isfinite(T)) or T.min() < 1.0 - 1e-9:
        raise HevError("sdp: the driver chain has states that never reach key-off")
    return T


class _Sweeper:
    """One Bellman sweep with either kernel, on fixed tables."""

    def __init__(self, pt, model, grid, tables, problem, keyoff, kernel, unservable_g):
        self.ptr, self.col, self.prob = model.csr()
        self.pend = np.ascontiguousarray(model.p_end, dtype=float)
        self.grid, self.t, self.kernel = grid, tables, kernel
        self.args = (float(pt.soc_min), float(pt.soc_max), float(problem.soc_ref), float(problem.delta),
                     float(keyoff.g_per_soc), float(keyoff.weight_g), float(keyoff.soc_target),
                     float(unservable_g))
        W, S = model.n, grid.s
        self.Jout, self.EJ = np.empty((W, S)), np.empty((W, S))
        self.pol = np.full((W, S), -1, dtype=np.int64)

    def __call__(self, J):
        g, t = self.grid, self.t
        if self.kernel == "numpy":
            Jn, self.EJ, self.pol = sweep_numpy(J, self.ptr, self.col, self.prob, t, self.pend, g, *self.args)
            both_inf = np.isinf(Jn) & np.isinf(J) & (Jn == J)
            with np.errstate(invalid="ignore"):
                diff = np.where(both_inf, 0.0, np.abs(Jn - J))
            return Jn, float(diff.max())
        res = sweep_numba(J, self.Jout, self.EJ, self.pol, self.ptr, self.col, self.prob, t.fuel_g, t.dsoc, t.braking,
                          t.act_ptr, t.act_idx, self.pend, g.soc, g.soc0, g.dsoc, *self.args)
        Jn = self.Jout.copy()
        return Jn, float(res)


def shift_operator(model: DriverModel) -> np.ndarray:
    """G = (I - M)^-1 M, M = diag(1 - p_end) P: the sum over the steps to come of a per-state shift."""
    M = (1.0 - model.p_end)[:, None] * model.P
    return np.linalg.solve(np.eye(model.n) - M, M)


def _iterate(sweep, J, G, tol, max_iter, progress, every=10) -> tuple[np.ndarray, int, float, float, list]:
    """Sweeps with the per-state shift correction every `every` sweeps, until the bound width <= tol.

    Bellman's operator B commutes with shifts u(w) that do not depend on SoC (the driver chain is
    exogenous and the SoC interpolation weights sum to 1): B(J + u) = BJ + M u. So with
    Delta = BJ - J, lo(w) = min_i Delta, hi(w) = max_i Delta: BJ + G lo <= J* <= BJ + G hi (the
    SSP form of MacQueen's bounds). The step adds G (lo + hi) / 2, which removes at once the slow
    mode of plain value iteration (the time to key-off, ~900 sweeps per factor e on the training
    chain), and stops when max(G (hi - lo)) <= tol: every J is then within tol of J*."""
    history, res, width, it = [], np.inf, np.inf, 0
    t0 = time.perf_counter()
    # no total: the sweep count is unknown; the postfix has the bound and an ETA from its decay
    with tqdm(desc="SDP value iteration", unit="sweep", disable=not progress, leave=False) as bar:
        while it < max_iter:
            Jn, res = sweep(J)
            it += 1
            if it % every == 0:
                D = Jn - J
                lo, hi = G @ D.min(axis=1), G @ D.max(axis=1)
                Jn = Jn + (0.5 * (lo + hi))[:, None]
                width = float((hi - lo).max())
                history.append((it, res, width))
                bar.update(every)
                bar.set_postfix(residual=f"{res:.2e}", bound=f"{width:.2e}", eta=_eta(history, tol, t0, it))
            J = Jn
            if width <= tol:
                break
    return J, it, res, width, history


def _eta(history, tol, t0, it) -> str:
    """Seconds left, from the geometric decay of the residual over the last progress updates."""
    if len(history) < 3 or not np.isfinite(history[-1][1]) or history[-1][1] <= 0:
        return "?"
    (i0, _, r0), (i1, _, r1) = history[-3], history[-1]
    if not (np.isfinite(r0) and r1 < r0):
        return "?"
    rate = np.log(r0 / r1) / (i1 - i0)
    left = max(0.0, np.log(r1 / tol) / rate)
    return f"{left * (time.perf_counter() - t0) / it:.0f}s"


def solve(pt: Powertrain, model: DriverModel, problem, sdp_cfg, *, progress: bool | None = None) -> SDPResult:
    """Value iteration from J = phi (key-off now) to sdp_cfg.tol_g."""
    kernel = str(sdp_cfg.kernel)
    if kernel not in KERNELS:
        raise HevError(f"sdp.kernel: '{kernel}' is not one of {', '.join(KERNELS)}")
    if not sdp_cfg.tol_g > 0.0 or not int(sdp_cfg.max_iterations) >= 1:
        raise HevError("sdp.tol_g must be > 0 and sdp.max_iterations >= 1")
    T = expected_steps(model)
    keyoff = make_keyoff(sdp_cfg, problem)
    t0 = time.perf_counter()
    grid, tables, _ = build_state_tables(pt, model, sdp_grid(pt, sdp_cfg))
    tables_s = time.perf_counter() - t0
    sweep = _Sweeper(pt, model, grid, tables, problem, keyoff, kernel, float(sdp_cfg.unservable_g))
    J0 = np.ascontiguousarray(np.broadcast_to(keyoff.cost(grid.soc), (model.n, grid.s)), dtype=float)
    sweep(J0)  # compile / load numba's cache outside the timing
    show = show_progress(sdp_cfg.progress if progress is None else progress)
    t1 = time.perf_counter()
    J, it, res, width, history = _iterate(sweep, J0, shift_operator(model), float(sdp_cfg.tol_g),
                                          int(sdp_cfg.max_iterations), show)
    kernel_s = time.perf_counter() - t1
    sweep(J)  # EJ and the policy of the converged J
    pol = np.where(sweep.pol >= 0, grid.pe_w[np.maximum(sweep.pol, 0)], np.nan)
    return SDPResult(J=J, EJ=sweep.EJ.copy(), policy_w=pol, p_end=model.p_end.copy(), grid=grid, keyoff=keyoff,
                     iterations=it, residual_g=res, error_bound_g=width, expected_steps_max=float(T.max()),
                     converged=width <= float(sdp_cfg.tol_g), kernel=kernel, kernel_s=kernel_s, tables_s=tables_s,
                     soc_ref=float(problem.soc_ref), delta=float(problem.delta), history=history)
