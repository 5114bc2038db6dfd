"""Replay buffers: the sum tree against brute force, sampling statistics, permanent rows, state."""

from __future__ import annotations

import numpy as np
import pytest

from hevems_cli.agents.replay import ReplayBuffer, SumTree


def _fill(buf: ReplayBuffer, n: int, rng, start: float = 0.0):
    obs = rng.normal(size=(n, 3))
    buf.add(obs, np.arange(n) + start, -np.ones(n), obs + 1, np.zeros(n))


def test_sum_tree_total_and_find_match_prefix_sums():
    rng = np.random.default_rng(0)
    tree = SumTree(37)
    p = rng.uniform(0.0, 5.0, 37)
    tree.set(np.arange(37), p)
    assert tree.total == pytest.approx(p.sum())
    tree.set(np.array([3, 3, 20]), np.array([9.0, 9.0, 0.5]))  # repeated index: one value
    p[3], p[20] = 9.0, 0.5
    assert tree.total == pytest.approx(p.sum())
    mass = rng.uniform(0.0, p.sum(), 1000)
    expect = np.searchsorted(np.cumsum(p), mass, side="right")  # brute force
    assert np.array_equal(tree.find(mass), expect)


def test_prioritised_sampling_frequencies_match_priorities():
    """Chi-square goodness of fit of 40 000 draws against p_i^alpha / sum (fixed seed)."""
    rng = np.random.default_rng(7)
    n, alpha = 20, 0.6
    buf = ReplayBuffer(3, n, prioritized=True, alpha=alpha, eps=0.0)
    _fill(buf, n, rng)
    td = rng.uniform(0.05, 3.0, n)
    buf.update_priorities(np.arange(n), td)
    expect = td ** alpha / np.sum(td ** alpha)
    counts = np.zeros(n)
    for _ in range(625):
        batch = buf.sample(64, rng)
        rows = batch.rows
        np.add.at(counts, rows, 1)
        assert np.array_equal(batch.action, rows.astype(np.float32))  # rows and data agree
    draws = counts.sum()
    chi2 = float(np.sum((counts - draws * expect) ** 2 / (draws * expect)))
    # 19 degrees of freedom: P(chi2 > 43.8) = 0.001; stratified sampling only lowers the spread
    assert chi2 < 43.8
    # and the test can fail: uniform frequencies are far off
    uniform = np.full(n, draws / n)
    assert float(np.sum((uniform - draws * expect) ** 2 / (draws * expect))) > 43.8 * 10


def test_importance_weights_are_normalised_inverse_probabilities():
    rng = np.random.default_rng(3)
    buf = ReplayBuffer(3, 8, prioritized=True, alpha=1.0, eps=0.0)
    _fill(buf, 8, rng)
    pr = np.array([1.0, 2.0, 3.0, 4.0, 1.0, 1.0, 2.0, 2.0])
    buf.update_priorities(np.arange(8), pr)
    rows, w = buf.sample(16, rng, beta=0.5)[-2:]
    prob = pr[rows] / pr.sum()
    raw = (8 * prob) ** -0.5
    assert w == pytest.approx(raw / raw.max(), rel=1e-6)


def test_uniform_replay_ring_overwrites_oldest_and_keeps_permanent_rows():
    rng = np.random.default_rng(1)
    buf = ReplayBuffer(3, capacity=5, permanent=2)
    demo = rng.normal(size=(2, 3))
    buf.preload(demo, np.array([100.0, 101.0]), np.zeros(2), demo, np.zeros(2), np.array([0.5, -0.5]))
    _fill(buf, 4, rng)  # actions 0..3
    _fill(buf, 3, rng, start=10.0)  # 10..12 overwrite 0, 1
    assert len(buf) == 7
    stored = set(buf.action[buf._valid_rows()].tolist())
    assert stored == {100.0, 101.0, 2.0, 3.0, 10.0, 11.0, 12.0}
    seen = set()
    for _ in range(200):
        batch = buf.sample(8, rng)
        seen |= set(batch.action.tolist())
        assert np.all(batch.weights == 1.0)
    assert seen == stored
    assert np.isnan(buf.expert[buf.permanent:]).all() and buf.expert[0] == 0.5
    with pytest.raises(ValueError, match="permanent"):
        buf.preload(demo, np.zeros(2), np.zeros(2), demo, np.zeros(2))


@pytest.mark.parametrize("prioritized", [False, True])
def test_state_dict_round_trip_resumes_the_same_batches(prioritized):
    rng = np.random.default_rng(5)
    a = ReplayBuffer(3, 50, prioritized=prioritized)
    _fill(a, 70, rng)
    a.update_priorities(np.arange(10), np.linspace(0.1, 2, 10))
    b = ReplayBuffer(3, 50, prioritized=prioritized)
    b.load_state_dict(a.state_dict())
    r1, r2 = np.random.default_rng(9), np.random.default_rng(9)
    for _ in range(5):
        batch_a, batch_b = a.sample(16, r1, 0.7), b.sample(16, r2, 0.7)
        assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(batch_a, batch_b, strict=True))
