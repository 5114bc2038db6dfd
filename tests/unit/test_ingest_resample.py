"""Resampling to 1 s: exact time averages (closed forms), no decimation, repairs, distance kept."""

from __future__ import annotations

import numpy as np
import pytest

from hevems_cli.ingest import resample as rs


def test_window_mean_is_exact_for_piecewise_linear():
    # y = 2t on [0, 10]: the mean over [a, b] is a + b (closed form)
    t = np.linspace(0.0, 10.0, 11)
    y = 2.0 * t
    lo = np.array([0.25, 3.0, 4.5])
    hi = np.array([1.75, 3.5, 9.0])
    assert np.allclose(rs.window_mean(t, y, lo, hi), lo + hi)


def test_window_mean_clips_to_the_data():
    t = np.array([0.0, 1.0, 2.0])
    y = np.array([0.0, 1.0, 0.0])
    # [-0.5, 0.5] clipped to [0, 0.5]: mean of t over it is 0.25; entirely outside: the end value
    got = rs.window_mean(t, y, np.array([-0.5, 5.0]), np.array([0.5, 6.0]))
    assert got == pytest.approx([0.25, 0.0])


def test_fine_log_is_time_averaged_not_decimated():
    # v(t) = V + A sin(w t) at 100 Hz; the 1 s centred mean is V + A sin(w g) sin(w/2)/(w/2)
    V, A, w = 10.0, 3.0, 2 * np.pi / 4.0
    t = np.arange(0, 60.0 + 1e-9, 0.01)
    v = V + A * np.sin(w * t)
    g = rs.grid(t[0], t[-1], 1.0)[1:-1]  # interior: full windows
    got = rs.resample(t, v, g, 1.0, 0.01)
    expected = V + A * np.sin(w * g) * np.sin(w / 2) / (w / 2)
    assert np.max(np.abs(got - expected)) < 1e-3
    decimated = V + A * np.sin(w * g)
    assert np.max(np.abs(got - decimated)) > 0.2  # the averaging really happened


def test_coarse_log_is_interpolated_unchanged():
    t = np.arange(0.0, 20.0)
    v = np.random.default_rng(0).uniform(0, 30, len(t))
    assert np.array_equal(rs.resample(t, v, t, 1.0, 1.0), v)


def test_distance_and_duration_survive_10hz_to_1hz():
    rng = np.random.default_rng(3)
    t1 = np.arange(0.0, 301.0)
    v1 = np.clip(np.cumsum(rng.normal(0, 0.8, len(t1))), 0, 30)
    v1[:5] = v1[-5:] = 0.0  # a trip starts and ends standing still
    t = np.arange(0.0, 300.0 + 1e-9, 0.1)
    v = np.interp(t, t1, v1)
    d10 = np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(t))
    g = rs.grid(t[0], t[-1], 1.0)
    out = rs.resample(t, v, g, 1.0, 0.1)
    d1 = np.sum(0.5 * (out[1:] + out[:-1]))
    assert g[-1] - g[0] == pytest.approx(t[-1] - t[0])
    assert d1 == pytest.approx(d10, rel=2e-3)


def test_channel_gaps_short_repaired_long_left_missing():
    t = np.arange(0.0, 100.0, 0.1)
    y = np.ones_like(t)
    y[100:130] = np.nan  # 3 s: repaired
    y[500:800] = np.nan  # 30 s: left missing
    g = rs.grid(0.0, t[-1], 1.0)
    out, gaps, repaired = rs.resample_channel(t, y, g, 1.0, 0.1, repair_max_s=10.0)
    assert repaired == 1
    assert len(gaps) == 1 and gaps[0][1] == pytest.approx(30.1, abs=0.05)
    assert np.all(np.isfinite(out[:49])) and np.all(np.isfinite(out[81:]))
    missing = np.flatnonzero(np.isnan(out))
    assert 50 <= missing[0] <= 51 and 79 <= missing[-1] <= 80
