"""Whole-file speed checks over the valid samples, block by block (bounded temporaries).

Each check compares a valid sample with its neighbours among the valid ones (the next, or the one
`m` samples on). `valid_blocks` walks the file BLOCK_ROWS rows at a time and starts each block with
the last few valid samples of the one before, so every pair is formed exactly once, from the same
numbers as over the whole file at once: the flags and counts are the same, while the temporaries
are a block's, not the file's (the whole-file versions held ~6 float64 copies of the samples).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from hevems_cli.ingest.columns import BLOCK_ROWS


def valid_blocks(t: np.ndarray, v: np.ndarray, valid: np.ndarray, overlap: int,
                 block: int = BLOCK_ROWS) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(t, v, row index) of the samples where `valid`, in file order; each block begins with the
    last `overlap` of the samples before it."""
    ct, cv, ci = np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64)
    for lo in range(0, len(t), block):
        m = valid[lo:lo + block]
        tt = np.concatenate([ct, t[lo:lo + block][m]])
        vv = np.concatenate([cv, v[lo:lo + block][m]])
        ii = np.concatenate([ci, np.flatnonzero(m) + lo])
        yield tt, vv, ii
        k = min(overlap, len(tt))
        ct, cv, ci = tt[len(tt) - k:], vv[len(tt) - k:], ii[len(tt) - k:]


def spikes(t: np.ndarray, v: np.ndarray, valid: np.ndarray, limit: float) -> np.ndarray:
    """Row indices of valid samples whose acceleration into and out of them (from and to the
    neighbouring valid samples) both exceed `limit` with opposite signs."""
    out = [np.zeros(0, dtype=np.int64)]
    for tt, vv, ii in valid_blocks(t, v, valid, overlap=2):
        if len(tt) < 3:
            continue
        a = np.diff(vv) / np.diff(tt)
        a_in, a_out = a[:-1], a[1:]
        spike = (np.abs(a_in) > limit) & (np.abs(a_out) > limit) & (np.sign(a_in) != np.sign(a_out))
        out.append(ii[1:-1][spike])
    return np.concatenate(out)


def steps_over(t: np.ndarray, v: np.ndarray, limit: float) -> int:
    """How many steps between consecutive finite speeds have |acceleration| > `limit`."""
    n = 0
    for tt, vv, _ii in valid_blocks(t, v, np.isfinite(v), overlap=1):
        if len(tt) > 1:
            n += int((np.abs(np.diff(vv) / np.diff(tt)) > limit).sum())
    return n


def sustained_blocks(t: np.ndarray, v: np.ndarray, period: float, standstill_mps: float,
                     window_s: float) -> Iterator[np.ndarray]:
    """|speed change| / time over windows of `window_s` (as stamped: m samples) between finite
    speeds, that hold no drop-out and where the vehicle moves at one end at least; block by block."""
    m = max(1, int(round(window_s / period)))
    for tt, vv, _ii in valid_blocks(t, v, np.isfinite(v), overlap=m):
        if len(tt) <= m:
            continue
        dt = tt[m:] - tt[:-m]
        use = (dt <= 1.5 * m * period) & (np.maximum(vv[m:], vv[:-m]) > standstill_mps)
        yield np.abs(vv[m:] - vv[:-m])[use] / dt[use]
