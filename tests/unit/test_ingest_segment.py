"""Segmentation rules on hand-built traces whose trips are known by construction."""

from __future__ import annotations

import numpy as np
import pytest

from hevems_cli.configs.ingest import SegmentConfig
from hevems_cli.ingest.segment import keep, piece_figures, segment

CFG = SegmentConfig(trip_gap_s=300, repair_max_s=10, standstill_s=600, standstill_speed_mps=0.3,
                    idle_keep_s=10, min_duration_s=60, min_distance_km=0.1)


def drive(t0: float, n: int, v: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    return t0 + np.arange(n, dtype=float), np.full(n, v)


def join(*parts):
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def test_gap_longer_than_trip_gap_ends_a_trip():
    t, v = join(drive(0, 200), drive(199 + 301, 200))  # 301 s without samples
    pieces = segment(t, v, CFG)
    assert [(p.i0, p.i1, p.end_reason) for p in pieces] == [(0, 199, "gap"), (200, 399, "end_of_file")]


def test_dropout_between_repair_limit_and_trip_gap_splits():
    t, v = join(drive(0, 200), drive(199 + 30, 200))  # 30 s: longer than 10, shorter than 300
    pieces = segment(t, v, CFG)
    assert [p.end_reason for p in pieces] == ["dropout", "end_of_file"]
    assert pieces[1].start_reason == "dropout"


def test_short_gap_is_bridged():
    t, v = join(drive(0, 200), drive(199 + 8, 200))  # 8 s: repaired, one trip
    pieces = segment(t, v, CFG)
    assert len(pieces) == 1
    dur, dist = piece_figures(t, v, pieces[0])
    assert dur == pytest.approx(399 + 7)
    assert dist == pytest.approx(10.0 * dur / 1000.0)  # straight line at 10 m/s across the gap


def test_long_standstill_ends_a_trip_and_keeps_some_idle():
    t, v = join(drive(0, 200), drive(200, 700, 0.0), drive(900, 200))
    pieces = segment(t, v, CFG)
    assert [p.end_reason for p in pieces] == ["standstill", "end_of_file"]
    a, b = pieces
    assert t[a.i1] == pytest.approx(200 + CFG.idle_keep_s)  # first standstill sample + idle kept
    assert t[b.i0] == pytest.approx(899 - CFG.idle_keep_s)


def test_standstill_shorter_than_limit_stays_in_the_trip():
    t, v = join(drive(0, 200), drive(200, 500, 0.0), drive(700, 200))
    assert len(segment(t, v, CFG)) == 1


def test_too_short_pieces_are_dropped():
    t, v = join(drive(0, 50), drive(49 + 400, 200), drive(649 + 400, 100, 0.5))
    pieces = segment(t, v, CFG)
    assert len(pieces) == 3
    kept = [keep(t, v, p, CFG) for p in pieces]
    # 49 s (too short), 199 s at 10 m/s (kept), 99 s at 0.5 m/s = 50 m (too little distance)
    assert kept == [False, True, False]
