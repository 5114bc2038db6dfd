"""GPS outliers, found block by block: a fix farther than `jump_m` from the median of the fixes in
the 5 s around it (or off the globe, or 0/0).

The median window runs over the valid fixes in file order, the first and last fix repeated at the
two ends (np.pad's 'edge'); it is carried from block to block, so the medians, and the fixes
flagged, are those of the whole file at once while only a block and 2 x half fixes are held.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from hevems_cli.ingest.columns import Columns

EARTH_RADIUS_M = 6371008.8
_MEDIAN_BLOCK = 4096  # windows per np.median call: its copy is then 4096 x window, not file x window


def _medians(x: np.ndarray, width: int) -> np.ndarray:
    view = sliding_window_view(x, width)
    out = np.empty(len(view))
    for lo in range(0, len(view), _MEDIAN_BLOCK):
        out[lo:lo + _MEDIAN_BLOCK] = np.median(view[lo:lo + _MEDIAN_BLOCK], axis=1)
    return out


class _Window:
    """Fixes seen but not yet judged (each needs `half` fixes after it), behind `half` judged ones."""

    def __init__(self, half: int):
        self.half = half
        self.lat = self.lon = self.idx = None

    def push(self, lat: np.ndarray, lon: np.ndarray, idx: np.ndarray, jump_m: float) -> np.ndarray:
        if not len(lat):
            return np.zeros(0, dtype=np.int64)
        if self.lat is None:  # the first fix, repeated before it
            h = self.half
            self.lat, self.lon, self.idx = np.full(h, lat[0]), np.full(h, lon[0]), np.full(h, -1)
        self.lat = np.concatenate([self.lat, lat])
        self.lon = np.concatenate([self.lon, lon])
        self.idx = np.concatenate([self.idx, idx])
        return self._judge(jump_m)

    def finish(self, jump_m: float) -> np.ndarray:
        """The last fixes, the last one repeated after them."""
        if self.lat is None:
            return np.zeros(0, dtype=np.int64)
        h = self.half
        self.lat = np.concatenate([self.lat, np.full(h, self.lat[-1])])
        self.lon = np.concatenate([self.lon, np.full(h, self.lon[-1])])
        self.idx = np.concatenate([self.idx, np.full(h, -1)])
        return self._judge(jump_m)

    def _judge(self, jump_m: float) -> np.ndarray:
        h = self.half
        n = len(self.lat) - 2 * h  # fixes with their whole window
        if n <= 0:
            return np.zeros(0, dtype=np.int64)
        mlat = _medians(self.lat, 2 * h + 1)
        mlon = _medians(self.lon, 2 * h + 1)
        lat, lon, idx = self.lat[h:h + n], self.lon[h:h + n], self.idx[h:h + n]
        dy = np.radians(lat - mlat) * EARTH_RADIUS_M
        dx = np.radians(lon - mlon) * EARTH_RADIUS_M * np.cos(np.radians(mlat))
        out = idx[np.hypot(dx, dy) > jump_m]
        self.lat, self.lon, self.idx = self.lat[-2 * h:], self.lon[-2 * h:], self.idx[-2 * h:]
        return out


def gps_jumps(chans: Columns, period: float, jump_m: float) -> np.ndarray:
    """Sorted row indices of the bad fixes of `chans` (lat_deg and lon_deg)."""
    half = max(2, int(round(2.5 / max(period, 1e-3))))
    window = _Window(half)
    off_globe, jumps, n_ok = [], [], 0
    for (lo, lat), (_, lon) in zip(chans.blocks("lat_deg"), chans.blocks("lon_deg"), strict=True):
        off = (np.abs(lat) > 90) | (np.abs(lon) > 180) | ((lat == 0) & (lon == 0))
        off_globe.append(np.flatnonzero(off) + lo)
        ok = np.flatnonzero(np.isfinite(lat) & np.isfinite(lon) & ~off)
        n_ok += len(ok)
        jumps.append(window.push(lat[ok], lon[ok], ok + lo, jump_m))
    jumps.append(window.finish(jump_m))
    out = np.concatenate(off_globe) if off_globe else np.zeros(0, dtype=np.int64)
    if n_ok < 5:  # too few fixes for a median: only those off the globe
        return out
    return np.union1d(out, np.concatenate(jumps)).astype(np.int64)
