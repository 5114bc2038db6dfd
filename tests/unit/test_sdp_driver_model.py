"""The driver Markov chain: estimation gives back a known chain, smoothing, key-off, the artefact."""

from __future__ import annotations

import numpy as np
import pytest

from hevems_cli.cycles import Cycle
from hevems_cli.sdp import driver_model as dm

GRID = dm.StateGrid(kind="va", speed_step_mps=1.0, speed_max_mps=2.0, accel_step_mps2=1.0, accel_max_mps2=1.0)  # 3 x 3


def known_chain(seed: int = 3) -> dm.DriverModel:
    """A chain on the 9 states with 2-4 successors each and key-off from the standstill states."""
    rng = np.random.default_rng(seed)
    W = GRID.n
    P = np.zeros((W, W))
    for w in range(W):
        succ = rng.choice(W, size=rng.integers(2, 5), replace=False)
        P[w, succ] = rng.uniform(0.2, 1.0, size=len(succ))
    P /= P.sum(axis=1, keepdims=True)
    p_end = np.where(GRID.split(np.arange(W))[0] == 0, 0.05, 0.0)
    z = np.zeros(W)
    return dm.DriverModel(grid=GRID, P=P, p_end=p_end, counts=np.zeros((W, W)), ends=z, visits=z,
                          speed_rep_mps=z, accel_rep_mps2=z, power_rep_w=z, alpha=0.0, dt_s=1.0)


def sample_trips(chain: dm.DriverModel, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [chain.sample(rng, start=int(rng.integers(chain.n))) for _ in range(n)]


def test_sampled_trips_give_back_the_chain():
    """Total-variation distance (key-off as an outcome) of the estimate to the true chain, worst
    state: shrinks like 1/sqrt(visits); <= 0.05 from 4000 trips (~60 visits... x 9 states)."""
    chain = known_chain()
    dists = []
    for n in (50, 500, 4000):
        est = dm.estimate_from_states(GRID, sample_trips(chain, n, seed=n), alpha=1e-3)
        dists.append(dm.distance(est, chain))
    assert dists[0] > dists[1] > dists[2], dists
    assert dists[2] <= 0.05, dists
    # the estimate's key-off probabilities: zero where the true chain never ends (no smoothing mass)
    est = dm.estimate_from_states(GRID, sample_trips(chain, 4000, seed=1), alpha=1e-3)
    moving = GRID.split(np.arange(GRID.n))[0] > 0
    assert np.all(est.p_end[moving] < 1e-5)
    np.testing.assert_allclose(est.p_end[~moving], 0.05, atol=0.01)


def test_rows_are_distributions_and_unvisited_states_get_the_prior():
    seqs = [np.array([GRID.index(0, 0), GRID.index(1, 1), GRID.index(2, 0), GRID.index(1, -1), GRID.index(0, 0)])]
    est = dm.estimate_from_states(GRID, seqs, alpha=1.0)
    np.testing.assert_allclose(est.P.sum(axis=1), 1.0, atol=1e-12)
    assert np.all((est.p_end >= 0) & (est.p_end <= 1))
    never = int(GRID.index(2, 1))  # v = 2 m/s, a = +1: never visited
    assert est.visits[never] == 0
    # prior: the kinematic successor v + a dt = 3 m/s clamps to the top speed bin (2 m/s); its
    # accelerations as seen there (only a = 0 seen at 2 m/s)
    assert est.P[never].argmax() == GRID.index(2, 0)
    assert est.P[never, GRID.index(2, 0)] == pytest.approx(1.0)
    # pooled key-off of its speed bin: the top bin never ends a trip
    assert est.p_end[never] == 0.0
    # a visited standstill state: (1 end + alpha * pooled rate 1/2) / (2 visits + alpha)
    assert est.p_end[GRID.index(0, 0)] == pytest.approx((1 + 0.5) / (2 + 1))


def test_estimate_from_cycles_and_artefact_roundtrip(tmp_path):
    t = np.arange(8.0)
    v = np.array([0, 1, 2, 2, 2, 1, 0, 0], dtype=float)
    cycles = [Cycle("trip_a", t, v), Cycle("trip_b", t, v[::-1].copy())]
    est = dm.estimate(cycles, GRID, alpha=0.5)
    assert est.trips == ["trip_a", "trip_b"]
    assert est.visits.sum() == 14 and est.ends.sum() == 2
    # representatives: the mean of what was observed in the state
    w = int(GRID.index(0.5, 1.0))
    assert est.speed_rep_mps[w] == pytest.approx(0.5) and est.accel_rep_mps2[w] == pytest.approx(1.0)
    dm.save(est, tmp_path)
    back = dm.load(tmp_path)
    assert back.trips == est.trips and back.grid == est.grid
    for k in dm.ARRAYS:
        np.testing.assert_array_equal(getattr(back, k), getattr(est, k))


def test_transition_figure(tmp_path):
    from hevems_cli.sdp.plots import plot_transitions

    est = dm.estimate_from_states(GRID, sample_trips(known_chain(), 200, seed=0), alpha=1.0)
    path = plot_transitions(est, tmp_path / "transitions.png")
    assert path.stat().st_size > 1000
