"""The numba DP kernels: backward recursion (seed Eq. 17) and the forward pass.

Cost-to-go J[k, i] at SoC grid point i before step k:
    J[k, i] = min_j  stage_cost(fuel[k, j], s') + J[k + 1](s'),   s' = SoC after step k
with J[k + 1](s') piecewise linear in SoC. Infeasible (machine or battery limits, SoC window) is
+inf; an interpolation touching an infinite neighbour with non-zero weight is +inf and never
multiplies inf by 0, so no NaN can appear.

Boundary knots (the "boundary line" of Sundstrom, Ambuhl & Guzzella, 2009). With a hard terminal
band, the set of SoC from which the band is still reachable is an interval [lo_k, hi_k] whose
ends fall between grid points; the cost-to-go has a kink there (flat inside, the exact penalty
of `Terminal.grid_value` outside). Interpolating straight across that kink overestimates the cost
of states near the edge, which biased the optimum on cycles whose trajectory must hug the edge
(NEDC, HWFET: about 2 % on cost at the default grid). So each stage also carries the interval and
the cost-to-go at its ends, evaluated by the same recursion, and interpolation goes through those
two extra knots. For the constant battery the interval follows exactly from the per-step extreme
SoC changes; for the table battery it is found by bisection on the model's `battery_step`.

Three inner loops, one recursion:
- shift (constant battery, traction steps): s' = soc[i] + dsoc[k, j] is the grid shifted by a
  per-action constant, so the interpolation offset and weight are the same for every i and the
  loop over i is a straight vectorisable sweep (the at most two states whose s' falls in a cell
  holding a knot are evaluated separately).
- cap (constant battery, braking steps): s' = soc[i] + dsoc[k, 0], then the regen cap of
  `battery_step(braking=True)` (a step that would end above soc_max ends at max(SoC, soc_max));
  tests check it against `battery_step` at every grid point of every braking step.
- general (table battery, SoC-dependent rate): s' from the model's `battery_step` per (i, j).
  Calling a model function that takes `pt` costs ~100-200 ns per call (numba copies and
  reference-counts the arrays inside the named tuple), which is why the constant battery uses
  the first two loops, with the model's own per-step SoC change from `step_table`.
"""

from __future__ import annotations

import math
import os

# libgomp's default barrier spins for milliseconds: on a shared 2-core machine a thread waiting
# for a descheduled partner burns its core, and the per-step barrier made the kernel 30-100x
# slower under load (measured: 2-6 s instead of 0.06 s on UDDS). Passive waiting costs a few
# microseconds per step when the machine is idle. Read when numba first starts its OpenMP pool;
# a value set by the user wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
from numba import njit, prange  # noqa: E402

from hevems_cli.model import powertrain  # noqa: E402

# interpolation positions within SNAP (in grid cells) of a grid point are taken as that point:
# a transition that lands on a grid point up to rounding must not pick up an infinite neighbour
SNAP = 1e-9
# the model's SoC window tolerance (powertrain.battery_step)
WINDOW_EPS = 1e-12
# a reachable-interval end closer than this (SoC) to the grid's end is the grid's end: no knot
KNOT_EPS = 1e-12
BISECT_ITERS = 60  # halves a 0.7-wide SoC bracket to ~1e-18
# columns of the per-stage knot array: lower knot SoC, its cost-to-go, upper knot SoC, its cost
KL, JKL, KU, JKU = 0, 1, 2, 3


# ---------------------------------------------------------------- interpolation


@njit(cache=True)
def _lerp(xa, ya, xb, yb, x):
    """Linear between (xa, ya) and (xb, yb); an infinite end is returned as inf, never as NaN."""
    if xb - xa <= 0.0:
        return ya if x <= xa else yb
    w = (x - xa) / (xb - xa)
    if w <= 0.0:
        return ya
    if w >= 1.0:
        return yb
    return ya * (1.0 - w) + yb * w


@njit(cache=True)
def interp_ctg(jrow, s0, ds, x, kl, jkl, ku, jku):
    """Cost-to-go at SoC x: piecewise linear through the grid row and the knots (kl, jkl), (ku, jku).

    A knot is absent when its SoC is NaN. inf outside the grid.
    """
    n = jrow.shape[0]
    u = (x - s0) / ds
    if u < -SNAP or u > n - 1 + SNAP:
        return math.inf
    i = int(math.floor(u))
    f = u - i
    if f < SNAP:
        f = 0.0
    elif f > 1.0 - SNAP:
        i += 1
        f = 0.0
    if i < 0:
        i = 0
    if i > n - 1:
        i = n - 1
    if f == 0.0:
        return jrow[i]
    xl = s0 + i * ds
    xr = s0 + (i + 1) * ds
    ya = jrow[i]
    yb = jrow[i + 1]
    inl = kl > xl and kl < xr
    inu = ku > xl and ku < xr
    if inl and inu:
        if x <= kl:
            return _lerp(xl, ya, kl, jkl, x)
        if x <= ku:
            return _lerp(kl, jkl, ku, jku, x)
        return _lerp(ku, jku, xr, yb, x)
    if inl:
        if x <= kl:
            return _lerp(xl, ya, kl, jkl, x)
        return _lerp(kl, jkl, xr, yb, x)
    if inu:
        if x <= ku:
            return _lerp(xl, ya, ku, jku, x)
        return _lerp(ku, jku, xr, yb, x)
    return ya * (1.0 - f) + yb * f


@njit(cache=True)
def knot_cell(s0, ds, n, knot):
    """Index c of the grid cell (c, c + 1) holding `knot` strictly inside, or -1."""
    if not (knot == knot):  # NaN: no knot
        return -1
    c = int(math.floor((knot - s0) / ds))
    if c < 0 or c > n - 2:
        return -1
    if knot > s0 + c * ds and knot < s0 + (c + 1) * ds:
        return c
    return -1


@njit(cache=True)
def _shift_offset(dsoc, ds):
    """Index offset m and weight f of a SoC change dsoc on a grid of step ds (snapped)."""
    d = dsoc / ds
    m = math.floor(d)
    f = d - m
    if f < SNAP:
        f = 0.0
    elif f > 1.0 - SNAP:
        m += 1.0
        f = 0.0
    return int(m), f


@njit(cache=True)
def constant_transition(soc, dsoc, braking, soc_min, soc_max):
    """`battery_step` for a SoC-independent rate: (next SoC, inside the window).

    dsoc is step_table's rate * dt; braking applies battery_step's regen cap.
    """
    nxt = soc + dsoc
    if braking and nxt > soc_max:  # regen that would overfill is cut (friction takes it)
        nxt = max(soc, soc_max)
    return nxt, (nxt >= soc_min - WINDOW_EPS) and (nxt <= soc_max + WINDOW_EPS)


# ---------------------------------------------------------------- one backward step on [i0, i1)


@njit(cache=True)
def _window_range(soc, dso, wlo, whi, i0, i1):
    """[lo, hi) of i in [i0, i1) with wlo <= soc[i] + dso <= whi, using the model's own sum."""
    lo = i0
    while lo < i1 and soc[lo] + dso < wlo:
        lo += 1
    hi = i1
    while hi > lo and soc[hi - 1] + dso > whi:
        hi -= 1
    return lo, hi


@njit(cache=True)
def _sweep(jn, jk, soc, a, b, m, f, fj, dso, soc_ref, delta):
    """jk[i] = min(jk[i], L + J_next(soc[i] + dso)) for i in [a, b) by the fixed offset (m, f)."""
    if f == 0.0:
        for i in range(a, b):
            t = min(soc[i] + dso - soc_ref, 0.0)
            jk[i] = min(jk[i], fj + delta * t * t + jn[i + m])
    else:
        g = 1.0 - f
        for i in range(a, b):
            t = min(soc[i] + dso - soc_ref, 0.0)
            jk[i] = min(jk[i], fj + delta * t * t + (jn[i + m] * g + jn[i + m + 1] * f))


@njit(cache=True)
def _step_shift(pt, jn, jk, soc, i0, i1, fuel_row, dsoc_row, idx, soc_ref, delta, s0, ds, kn, cl, cu):
    """One traction step, constant battery, SoC points [i0, i1): the vectorisable sweep."""
    n = jn.shape[0]
    wlo = pt.soc_min - WINDOW_EPS
    whi = pt.soc_max + WINDOW_EPS
    for p in range(idx.shape[0]):
        j = idx[p]
        dso = dsoc_row[j]
        fj = fuel_row[j]
        m, f = _shift_offset(dso, ds)
        # interpolation stays on the grid and the next SoC inside the model's window
        lo, hi = _window_range(soc, dso, wlo, whi, max(i0, -m), min(i1, n - m - (1 if f > 0.0 else 0)))
        if f == 0.0:
            _sweep(jn, jk, soc, lo, hi, m, f, fj, dso, soc_ref, delta)
            continue
        # states landing in a cell with a knot: through the knot, not across it
        e1 = cl - m if cl >= 0 else -1
        e2 = cu - m if cu >= 0 else -1
        if e1 > e2:
            e1, e2 = e2, e1
        start = lo
        for e in (e1, e2):
            if e >= start and e < hi:
                _sweep(jn, jk, soc, start, e, m, f, fj, dso, soc_ref, delta)
                nxt = soc[e] + dso
                t = min(nxt - soc_ref, 0.0)
                c = fj + delta * t * t + interp_ctg(jn, s0, ds, nxt, kn[KL], kn[JKL], kn[KU], kn[JKU])
                jk[e] = min(jk[e], c)
                start = e + 1
        _sweep(jn, jk, soc, start, hi, m, f, fj, dso, soc_ref, delta)


@njit(cache=True)
def _step_cap(pt, jn, jk, soc, i0, i1, fuel0, dsoc0, soc_ref, delta, s0, ds, kn):
    """One braking step, constant battery: the single engine-off action with the regen cap."""
    smin = pt.soc_min
    smax = pt.soc_max
    for i in range(i0, i1):
        nxt, ok = constant_transition(soc[i], dsoc0, True, smin, smax)
        if not ok:
            continue
        c = powertrain.stage_cost(fuel0, nxt, soc_ref, delta) + interp_ctg(jn, s0, ds, nxt, kn[KL], kn[JKL], kn[KU],
                                                                    kn[JKU])
        if c < jk[i]:
            jk[i] = c


@njit(cache=True)
def _step_general(pt, jn, jk, soc, i0, i1, fuel_row, pb_row, idx, dt, braking, soc_ref, delta, s0, ds, kn):
    """One step through the model's battery_step per SoC point (table battery)."""
    for p in range(idx.shape[0]):
        j = idx[p]
        for i in range(i0, i1):
            nxt, ok = powertrain.battery_step(pt, pb_row[j], soc[i], dt, braking)
            if ok:
                c = powertrain.stage_cost(fuel_row[j], nxt, soc_ref, delta) + interp_ctg(jn, s0, ds, nxt, kn[KL], kn[JKL],
                                                                                 kn[KU], kn[JKU])
                if c < jk[i]:
                    jk[i] = c


# ---------------------------------------------------------------- reachable interval and knots


@njit(cache=True)
def _next_soc(pt, x, k, j, pb, dsoc, dt, braking, soc_dependent):
    if soc_dependent:
        return powertrain.battery_step(pt, pb[k, j], x, dt[k], braking[k])
    return constant_transition(x, dsoc[k, j], braking[k], pt.soc_min, pt.soc_max)


@njit(cache=True)
def value_at(pt, x, k, jn, kn, fuel, pb, dsoc, dt, braking, idx, soc_ref, delta, s0, ds, soc_dependent):
    """The recursion at one off-grid SoC x of stage k: min over actions of L + J_{k+1}(s')."""
    best = math.inf
    for p in range(idx.shape[0]):
        j = idx[p]
        nxt, ok = _next_soc(pt, x, k, j, pb, dsoc, dt, braking, soc_dependent)
        if ok:
            c = powertrain.stage_cost(fuel[k, j], nxt, soc_ref, delta) + interp_ctg(jn, s0, ds, nxt, kn[KL], kn[JKL],
                                                                            kn[KU], kn[JKU])
            if c < best:
                best = c
    return best


@njit(cache=True)
def _bisect_edge(pt, k, j, pb, dsoc, dt, braking, target, upper, g_lo, g_hi):
    """upper: largest x in [g_lo, g_hi] with s'(x) <= target; else smallest x with s'(x) >= target.

    s'(x) is non-decreasing in x. Returns NaN when no x qualifies or s' is infeasible there.
    """
    n_lo, _ = _next_soc(pt, g_lo, k, j, pb, dsoc, dt, braking, True)
    n_hi, _ = _next_soc(pt, g_hi, k, j, pb, dsoc, dt, braking, True)
    if upper:
        if n_hi <= target:
            x = g_hi
        elif n_lo > target:
            return math.nan
        else:
            a, b = g_lo, g_hi  # s'(a) <= target < s'(b)
            for _ in range(BISECT_ITERS):
                mid = 0.5 * (a + b)
                nm, _ = _next_soc(pt, mid, k, j, pb, dsoc, dt, braking, True)
                if nm <= target:
                    a = mid
                else:
                    b = mid
            x = a
    else:
        if n_lo >= target:
            x = g_lo
        elif n_hi < target:
            return math.nan
        else:
            a, b = g_lo, g_hi  # s'(a) < target <= s'(b)
            for _ in range(BISECT_ITERS):
                mid = 0.5 * (a + b)
                nm, _ = _next_soc(pt, mid, k, j, pb, dsoc, dt, braking, True)
                if nm >= target:
                    b = mid
                else:
                    a = mid
            x = b
    _, ok = _next_soc(pt, x, k, j, pb, dsoc, dt, braking, True)
    return x if ok else math.nan


@njit(cache=True)
def reach_interval(pt, k, lo1, hi1, pb, dsoc, dt, braking, idx, g_lo, g_hi, soc_dependent):
    """[lo_k, hi_k]: SoC before step k from which some action lands in [lo1, hi1] (empty: lo > hi).

    Constant battery: s' = x + d (regen cap on braking steps), so the ends follow from the
    largest and smallest d. Table battery: bisection per action, most charging / discharging
    action first (s' is monotone in battery power).
    """
    if lo1 > hi1:
        return 1.0, 0.0
    if not soc_dependent:
        dmin = math.inf
        dmax = -math.inf
        for p in range(idx.shape[0]):
            d = dsoc[k, idx[p]]
            dmin = min(dmin, d)
            dmax = max(dmax, d)
        if braking[k] and hi1 >= pt.soc_max - WINDOW_EPS:
            hi = g_hi  # the cap keeps every start at or below soc_max
        else:
            hi = min(hi1 - dmin, g_hi)
        lo = max(lo1 - dmax, g_lo)
        return lo, hi
    order = np.argsort(pb[k, idx])  # ascending battery power: most charging first
    lo = math.nan
    for q in range(order.shape[0]):
        x = _bisect_edge(pt, k, idx[order[q]], pb, dsoc, dt, braking, lo1, False, g_lo, g_hi)
        if x == x:
            lo = x
            break
    hi = math.nan
    for q in range(order.shape[0] - 1, -1, -1):
        x = _bisect_edge(pt, k, idx[order[q]], pb, dsoc, dt, braking, hi1, True, g_lo, g_hi)
        if x == x:
            hi = x
            break
    if not (lo == lo) or not (hi == hi):
        return 1.0, 0.0
    return lo, hi


@njit(cache=True)
def stage_knots(pt, k, J, reach, knots, fuel, pb, dsoc, dt, braking, idx, soc_ref, delta, s0, ds, g_lo, g_hi,
                soc_dependent):
    """Fill reach[k] and knots[k] from stage k + 1 (J[k] must already hold the grid values)."""
    lo, hi = reach_interval(pt, k, reach[k + 1, 0], reach[k + 1, 1], pb, dsoc, dt, braking, idx, g_lo, g_hi,
                            soc_dependent)
    reach[k, 0] = lo
    reach[k, 1] = hi
    knots[k, KL] = math.nan
    knots[k, JKL] = math.nan
    knots[k, KU] = math.nan
    knots[k, JKU] = math.nan
    if lo > hi:
        return
    jn = J[k + 1]
    kn = knots[k + 1]
    if lo > g_lo + KNOT_EPS:
        v = value_at(pt, lo, k, jn, kn, fuel, pb, dsoc, dt, braking, idx, soc_ref, delta, s0, ds, soc_dependent)
        if v < math.inf:
            knots[k, KL] = lo
            knots[k, JKL] = v
    if hi < g_hi - KNOT_EPS:
        v = value_at(pt, hi, k, jn, kn, fuel, pb, dsoc, dt, braking, idx, soc_ref, delta, s0, ds, soc_dependent)
        if v < math.inf:
            knots[k, KU] = hi
            knots[k, JKU] = v


# ---------------------------------------------------------------- the passes


@njit(parallel=True, cache=True)
def backward_numba(pt, J, reach, knots, k_hi, k_lo, soc, s0, ds, g_lo, g_hi, fuel, pb, dsoc, dt, braking,
                   act_ptr, act_idx, soc_ref, delta, soc_dependent, nblocks):
    """Fill J[k], reach[k], knots[k] for k = k_hi - 1 down to k_lo from stage k_hi.

    The SoC grid is split into `nblocks` blocks, one prange iteration each.
    """
    n_soc = J.shape[1]
    bs = (n_soc + nblocks - 1) // nblocks
    for k in range(k_hi - 1, k_lo - 1, -1):
        jn = J[k + 1]
        jk = J[k]
        kn = knots[k + 1]
        idx = act_idx[act_ptr[k]:act_ptr[k + 1]]
        cl = knot_cell(s0, ds, n_soc, kn[KL])
        cu = knot_cell(s0, ds, n_soc, kn[KU])
        if braking[k] and not soc_dependent:
            # one action over S points: cheaper than waking the threads for it
            for i in range(n_soc):
                jk[i] = math.inf
            _step_cap(pt, jn, jk, soc, 0, n_soc, fuel[k, idx[0]], dsoc[k, idx[0]], soc_ref, delta, s0, ds, kn)
        else:
            for b in prange(nblocks):
                i0 = b * bs
                i1 = min(n_soc, i0 + bs)
                for i in range(i0, i1):
                    jk[i] = math.inf
                if not soc_dependent:
                    _step_shift(pt, jn, jk, soc, i0, i1, fuel[k], dsoc[k], idx, soc_ref, delta, s0, ds, kn, cl, cu)
                else:
                    _step_general(pt, jn, jk, soc, i0, i1, fuel[k], pb[k], idx, dt[k], braking[k], soc_ref, delta,
                                  s0, ds, kn)
        stage_knots(pt, k, J, reach, knots, fuel, pb, dsoc, dt, braking, idx, soc_ref, delta, s0, ds, g_lo, g_hi,
                    soc_dependent)


@njit(cache=True)
def _distance_to_finite(jrow, s0, ds, x):
    """Distance in SoC from x to the nearest grid point with a finite cost-to-go (inf if none)."""
    best = math.inf
    for i in range(jrow.shape[0]):
        if jrow[i] < math.inf:
            d = abs(s0 + i * ds - x)
            if d < best:
                best = d
    return best


@njit(cache=True)
def forward_numba(pt, J, knots, soc_init, s0, ds, fuel, pb, dsoc, dt, braking, act_ptr, act_idx, soc_ref, delta,
                  soc_dependent):
    """From SoC_0, re-minimise stage cost + interpolated J[k+1] at the actual SoC of every step.

    Returns (action index per step, SoC [N+1], fallbacks). A fallback step is one where no action
    reaches a state with finite cost-to-go from the actual (off-grid) SoC; it then steers towards
    the nearest state that has one (least stage cost among equals) and is counted.
    """
    n = dt.shape[0]
    jsel = np.zeros(n, dtype=np.int64)
    socs = np.empty(n + 1)
    socs[0] = soc_init
    soc = soc_init
    fallbacks = 0
    nxts = np.empty(pb.shape[1])
    oks = np.zeros(pb.shape[1], dtype=np.bool_)
    for k in range(n):
        jrow = J[k + 1]
        kn = knots[k + 1]
        a0 = act_ptr[k]
        a1 = act_ptr[k + 1]
        for p in range(a0, a1):
            nxts[p - a0], oks[p - a0] = _next_soc(pt, soc, k, act_idx[p], pb, dsoc, dt, braking, soc_dependent)
        best = math.inf
        bj = -1
        bn = soc
        for p in range(a0, a1):
            if not oks[p - a0]:
                continue
            j = act_idx[p]
            nxt = nxts[p - a0]
            c = powertrain.stage_cost(fuel[k, j], nxt, soc_ref, delta) + interp_ctg(jrow, s0, ds, nxt, kn[KL], kn[JKL],
                                                                            kn[KU], kn[JKU])
            if c < best:
                best = c
                bj = j
                bn = nxt
        if bj < 0:
            fallbacks += 1
            best_d = math.inf
            best_c = math.inf
            for p in range(a0, a1):
                if not oks[p - a0]:
                    continue
                j = act_idx[p]
                nxt = nxts[p - a0]
                d = _distance_to_finite(jrow, s0, ds, nxt)
                c = powertrain.stage_cost(fuel[k, j], nxt, soc_ref, delta)
                if d < best_d or (d == best_d and c < best_c):
                    best_d = d
                    best_c = c
                    bj = j
                    bn = nxt
            if bj < 0:  # nothing feasible at this SoC at all: engine off, the model projects it
                bj = act_idx[a0]
                bn = nxts[0]  # engine off is the first action
        jsel[k] = bj
        soc = bn
        socs[k + 1] = soc
    return jsel, socs, fallbacks
