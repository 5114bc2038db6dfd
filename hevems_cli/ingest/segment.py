"""Cut a validated log into trips (docs/ingest.md, "Segmentation").

Over the samples with a valid speed, in time order:
- a gap (no valid sample) longer than `trip_gap_s` ends a trip: the vehicle was parked;
- a gap longer than `repair_max_s` (but not longer than `trip_gap_s`) splits it: a drop-out too
  long to invent the speed across; shorter gaps are repaired (a straight line, see resample.py);
- a standstill (speed below `standstill_speed_mps`) lasting longer than `standstill_s` ends a
  trip; `idle_keep_s` of idle stays at the end of the one and the start of the next;
- a piece shorter than `min_duration_s` or `min_distance_km` is dropped and counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hevems_cli.configs.ingest import SegmentConfig


@dataclass
class Piece:
    """Samples [i0, i1] (inclusive) of the valid-speed arrays, and why it starts and ends."""

    i0: int
    i1: int
    start_reason: str
    end_reason: str


def _split_standstills(t: np.ndarray, v: np.ndarray, piece: Piece, cfg: SegmentConfig) -> list[Piece]:
    i0, i1 = piece.i0, piece.i1
    still = v[i0:i1 + 1] < cfg.standstill_speed_mps
    if not still.any():
        return [piece]
    edges = np.diff(np.concatenate([[0], still.astype(np.int8), [0]]))
    run_start = np.flatnonzero(edges == 1) + i0
    run_end = np.flatnonzero(edges == -1) - 1 + i0
    out: list[Piece] = []
    cur, cur_reason = i0, piece.start_reason
    for a, b in zip(run_start, run_end, strict=True):
        if t[b] - t[a] <= cfg.standstill_s:
            continue
        end = int(np.searchsorted(t, t[a] + cfg.idle_keep_s, side="right") - 1)
        nxt = int(np.searchsorted(t, t[b] - cfg.idle_keep_s, side="left"))
        if end > cur:
            out.append(Piece(cur, end, cur_reason, "standstill"))
        cur, cur_reason = max(nxt, end + 1), "standstill"
    if cur < i1:
        out.append(Piece(cur, i1, cur_reason, piece.end_reason))
    return out


def segment(t: np.ndarray, v: np.ndarray, cfg: SegmentConfig) -> list[Piece]:
    """Pieces of the valid-speed samples (t strictly increasing, v finite)."""
    if len(t) < 2:
        return []
    gaps = np.diff(t)
    cut = np.flatnonzero(gaps > cfg.repair_max_s)
    pieces: list[Piece] = []
    start, reason = 0, "start_of_file"
    for c in cut:
        why = "gap" if gaps[c] > cfg.trip_gap_s else "dropout"
        pieces.append(Piece(start, int(c), reason, why))
        start, reason = int(c) + 1, why
    pieces.append(Piece(start, len(t) - 1, reason, "end_of_file"))
    out: list[Piece] = []
    for p in pieces:
        if p.i1 > p.i0:
            out.extend(_split_standstills(t, v, p, cfg))
    return out


def piece_figures(t: np.ndarray, v: np.ndarray, p: Piece) -> tuple[float, float]:
    """(duration s, distance km) of a piece, integrating straight across its repaired gaps."""
    tt, vv = t[p.i0:p.i1 + 1], v[p.i0:p.i1 + 1]
    dist = float(np.sum(0.5 * (vv[1:] + vv[:-1]) * np.diff(tt))) / 1000.0
    return float(tt[-1] - tt[0]), dist


def keep(t: np.ndarray, v: np.ndarray, p: Piece, cfg: SegmentConfig) -> bool:
    dur, dist = piece_figures(t, v, p)
    return dur >= cfg.min_duration_s and dist >= cfg.min_distance_km
