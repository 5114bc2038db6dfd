"""Resample a trip onto the model's time step (1 s) without decimating.

The samples are read as a piecewise-linear signal (which is also how short drop-outs are
repaired: a straight line across them). A log finer than the step is *time-averaged*: the value at
grid time g is the exact mean of that line over the window [g - dt/2, g + dt/2] centred on it, for
every channel. A sample is thus the value *at* t_k, as in any 1 Hz cycle file, and a step's
quantity is the mean of its two samples (the trapezoid), like the model's mean speed; users of a
logged engine power (expert=logged) do exactly that. A log as coarse as the step or coarser is
interpolated at the grid times (a 1 Hz log on whole seconds comes back unchanged).
Windows are clipped to the data; distance (the integral of speed) is preserved to within the
clipped half-windows at the two ends.
"""

from __future__ import annotations

import numpy as np


def grid(t0: float, t1: float, dt: float) -> np.ndarray:
    n = int(np.floor((t1 - t0) / dt + 1e-9)) + 1
    return t0 + dt * np.arange(n)


def _integral_at(t: np.ndarray, y: np.ndarray, cum: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Integral of the piecewise-linear y(t) from t[0] to x (x within [t[0], t[-1]])."""
    i = np.clip(np.searchsorted(t, x, side="right") - 1, 0, len(t) - 2)
    h = t[i + 1] - t[i]
    tau = x - t[i]
    slope = (y[i + 1] - y[i]) / h
    return cum[i] + y[i] * tau + 0.5 * slope * tau * tau


def window_mean(t: np.ndarray, y: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Exact mean of the piecewise-linear y(t) over [lo, hi] clipped to [t[0], t[-1]]."""
    if len(t) == 1:
        return np.full(len(lo), float(y[0]))
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))])
    a = np.clip(lo, t[0], t[-1])
    b = np.clip(hi, t[0], t[-1])
    width = b - a
    out = np.empty(len(lo))
    ok = width > 1e-9
    out[ok] = (_integral_at(t, y, cum, b[ok]) - _integral_at(t, y, cum, a[ok])) / width[ok]
    out[~ok] = np.interp(a[~ok], t, y)  # window entirely outside the data: the nearest value
    return out


def resample(t: np.ndarray, y: np.ndarray, g: np.ndarray, dt: float, period_s: float) -> np.ndarray:
    """y(t) on grid g (no NaN in y): interpolation for coarse logs, centred window mean for fine ones."""
    if period_s >= 0.999 * dt:
        return np.interp(g, t, y)
    return window_mean(t, y, g - 0.5 * dt, g + 0.5 * dt)


def resample_channel(t: np.ndarray, y: np.ndarray, g: np.ndarray, dt: float, period_s: float,
                     repair_max_s: float) -> tuple[np.ndarray, list[tuple[float, float]], int]:
    """A channel with missing values: runs up to `repair_max_s` are bridged, longer ones stay NaN.

    Returns (values on g, unrepaired (start_s, length_s) gaps relative to g[0], repaired gap count).
    """
    ok = np.isfinite(y)
    if ok.sum() == 0:
        return np.full(len(g), np.nan), [(0.0, float(g[-1] - g[0]))], 0
    tv, yv = t[ok], y[ok]
    out = resample(tv, yv, g, dt, period_s)
    # the missing stretches, including before the first and after the last valid sample
    starts = np.concatenate([[g[0]], tv[:-1], [tv[-1]]])
    ends = np.concatenate([[tv[0]], tv[1:], [g[-1]]])
    lengths = ends - starts
    interior = np.zeros(len(lengths), dtype=bool)
    interior[1:-1] = True
    threshold = np.where(interior, max(repair_max_s, 1.5 * period_s), repair_max_s)
    long_gap = lengths > threshold
    repaired = int(np.sum(interior & ~long_gap & (lengths > 1.5 * period_s)))
    gaps = []
    # a grid value whose window reaches into the gap interior is not data
    half = 0.0 if period_s >= 0.999 * dt else 0.5 * dt
    lo, hi = g - half, g + half
    for s, e in zip(starts[long_gap], ends[long_gap], strict=True):
        if e - s <= 0:
            continue
        inside = (hi > s + 1e-9) & (lo < e - 1e-9)
        out[inside] = np.nan
        gaps.append((float(s - g[0]), float(e - s)))
    return out, gaps, repaired
