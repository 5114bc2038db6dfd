"""The plain numpy implementation of the same backward recursion: the reference for tests and
benchmarks. One step at a time, vectorised over (SoC point, feasible action), with the same
boundary knots as the numba kernel (see `kernel`).

The constant battery's transition is soc + dsoc (step_table's SoC change, exact there), with the
regen cap of `battery_step(braking=True)` on braking steps, as in the numba kernel. The table
battery takes the next SoC from the model's `battery_step` through a small jitted loop, and its
reachable interval from the kernel's bisection (`kernel.reach_interval`): a reference for the
recursion, not a second model.
"""

from __future__ import annotations

import math
import os

import numpy as np
from numba import njit
from tqdm import tqdm

from hevems_cli.dp.kernel import JKL, JKU, KL, KNOT_EPS, KU, SNAP, WINDOW_EPS, reach_interval
from hevems_cli.model import powertrain


@njit(cache=True)
def transition_matrix(pt, pb_row, soc, dt, braking):
    """(next SoC [S, A], feasible [S, A]) from battery_step for every SoC point and action."""
    s = soc.shape[0]
    a = pb_row.shape[0]
    nxt = np.empty((s, a))
    ok = np.zeros((s, a), dtype=np.bool_)
    for i in range(s):
        for j in range(a):
            nxt[i, j], ok[i, j] = powertrain.battery_step(pt, pb_row[j], soc[i], dt, braking)
    return nxt, ok


def _lerp(xa, ya, xb, yb, x):
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.clip((x - xa) / (xb - xa), 0.0, 1.0)
        mid = ya * (1.0 - w) + yb * w
    return np.where(w <= 0.0, ya, np.where(w >= 1.0, yb, mid))


def interp_ctg_numpy(jrow: np.ndarray, s0: float, ds: float, x: np.ndarray, kn=None) -> np.ndarray:
    """Vectorised `kernel.interp_ctg`: piecewise linear through the grid and the knots of `kn`."""
    x = np.asarray(x, dtype=float)
    n = jrow.shape[0]
    u = (x - s0) / ds
    inside = (u >= -SNAP) & (u <= n - 1 + SNAP)
    i = np.floor(np.where(inside, u, 0.0))
    f = np.where(inside, u, 0.0) - i
    up = f > 1.0 - SNAP
    i = np.where(up, i + 1.0, i)
    f = np.where(up | (f < SNAP), 0.0, f)
    i = np.clip(i, 0, n - 1).astype(np.int64)
    i1 = np.minimum(i + 1, n - 1)
    ya, yb = jrow[i], jrow[i1]
    with np.errstate(invalid="ignore"):  # inf * 0 in branches np.where discards
        val = np.where(f == 0.0, ya, ya * (1.0 - f) + yb * f)
    if kn is not None:
        kl, jkl, ku, jku = kn[KL], kn[JKL], kn[KU], kn[JKU]
        xl, xr = s0 + i * ds, s0 + (i + 1) * ds
        on_cell = f > 0.0
        inl = on_cell & (kl > xl) & (kl < xr)  # NaN knots compare False
        inu = on_cell & (ku > xl) & (ku < xr)
        if inl.any() or inu.any():
            left = np.where(inl, kl, np.where(inu, ku, xl))
            yleft = np.where(inl, jkl, np.where(inu, jku, ya))
            # both knots in one cell: (xl, kl, ku, xr); one: (xl, k, xr)
            seg1 = _lerp(xl, ya, left, yleft, x)
            seg_both = np.where(x <= ku, _lerp(kl, jkl, ku, jku, x), _lerp(ku, jku, xr, yb, x))
            seg_one = _lerp(left, yleft, xr, yb, x)
            after = np.where(inl & inu, seg_both, seg_one)
            val = np.where(inl | inu, np.where(x <= left, seg1, after), val)
    return np.where(inside, val, np.inf)


def _transitions(pt, tables, k, idx, x):
    """Next SoC and feasibility for SoC points x [S] and the actions idx: [S, A]."""
    braking = bool(tables.braking[k])
    if tables.soc_dependent:
        return transition_matrix(pt, tables.pb_w[k, idx], np.asarray(x, dtype=float), tables.dt_s[k], braking)
    nxt = x[:, None] + tables.dsoc[k, idx][None, :]
    if braking:  # battery_step's regen cap
        nxt = np.where(nxt > pt.soc_max, np.maximum(x, pt.soc_max)[:, None], nxt)
    ok = (nxt >= pt.soc_min - WINDOW_EPS) & (nxt <= pt.soc_max + WINDOW_EPS)
    return nxt, ok


def _costs(pt, tables, k, idx, x, jn, kn, s0, ds, soc_ref, delta):
    """min over actions of stage cost + interpolated J_{k+1}, for SoC points x."""
    nxt, ok = _transitions(pt, tables, k, idx, x)
    t = np.minimum(nxt - soc_ref, 0.0)
    cost = tables.fuel_g[k, idx][None, :] + delta * t * t + interp_ctg_numpy(jn, s0, ds, nxt, kn)
    return np.where(ok, cost, np.inf).min(axis=1)


def _reach(pt, tables, k, idx, lo1, hi1, g_lo, g_hi):
    if lo1 > hi1:
        return 1.0, 0.0
    if tables.soc_dependent:
        t = tables
        return reach_interval(pt, k, lo1, hi1, t.pb_w, t.dsoc, t.dt_s, t.braking, idx, g_lo, g_hi, True)
    d = tables.dsoc[k, idx]
    hi = g_hi if (tables.braking[k] and hi1 >= pt.soc_max - WINDOW_EPS) else min(hi1 - d.min(), g_hi)
    return max(lo1 - d.max(), g_lo), hi


def backward_numpy(pt, grid, tables, j_terminal: np.ndarray, reach_n: tuple[float, float], knots_n: np.ndarray,
                   soc_ref: float, delta: float, progress: bool = False):
    """(J [N + 1, S], knots [N + 1, 4]) by the same recursion as `kernel.backward_numba`, in numpy."""
    n, soc, s0, ds = tables.n, grid.soc, grid.soc0, grid.dsoc
    g_lo, g_hi = grid.bounds(pt)
    J = np.empty((n + 1, grid.s))
    knots = np.full((n + 1, 4), np.nan)
    reach = np.zeros((n + 1, 2))
    J[n], knots[n], reach[n] = j_terminal, knots_n, reach_n
    for k in tqdm(range(n - 1, -1, -1), total=n, desc="DP backward (numpy)", unit="step",
                  disable=not progress or bool(os.environ.get("HEV_NO_PROGRESS")), leave=False):
        idx = tables.act_idx[tables.act_ptr[k]:tables.act_ptr[k + 1]]
        J[k] = _costs(pt, tables, k, idx, soc, J[k + 1], knots[k + 1], s0, ds, soc_ref, delta)
        lo, hi = _reach(pt, tables, k, idx, reach[k + 1, 0], reach[k + 1, 1], g_lo, g_hi)
        reach[k] = lo, hi
        if lo > hi:
            continue
        for pos, col, inner in ((lo, KL, lo > g_lo + KNOT_EPS), (hi, KU, hi < g_hi - KNOT_EPS)):
            if inner:
                v = float(_costs(pt, tables, k, idx, np.array([pos]), J[k + 1], knots[k + 1], s0, ds, soc_ref,
                                 delta)[0])
                if v < math.inf:
                    knots[k, col], knots[k, col + 1] = pos, v
    return J, knots
