"""n-step returns (`agents.nstep`): the rows against hand calculations and closed forms, the
agents' replay built from them (their TD target: tests/unit/test_agents.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hevems_cli.agents.base import Transition
from hevems_cli.agents.nstep import NStepWindow, episode_rows
from hevems_cli.agents.registry import make_agent
from hevems_cli.configs.train import DDPGConfig, DDPGExpertConfig, DQLConfig
from hevems_cli.errors import HevError


def _episode(rewards: list[float]) -> dict:
    t = len(rewards)
    return {"columns": {"obs": np.arange(t, dtype=np.float32)[:, None]},
            "reward": np.asarray(rewards, np.float32),
            "next_obs": np.arange(1, t + 1, dtype=np.float32)[:, None],
            "done": np.r_[np.zeros(t - 1), 1.0]}


def test_rows_by_hand():
    """n = 3, gamma = 0.5, rewards 1..5, the episode ending after step 5."""
    ep = _episode([1, 2, 3, 4, 5])
    rows = episode_rows(3, 0.5, ep["columns"], ep["reward"], ep["next_obs"], ep["done"])
    assert rows["obs"][:, 0].tolist() == [0, 1, 2, 3, 4]
    assert rows["reward"] == pytest.approx([1 + 0.5 * 2 + 0.25 * 3, 2 + 0.5 * 3 + 0.25 * 4, 3 + 0.5 * 4 + 0.25 * 5,
                                            4 + 0.5 * 5, 5])
    assert rows["steps"].tolist() == [3, 3, 3, 2, 1]
    assert rows["next_obs"][:, 0].tolist() == [3, 4, 5, 5, 5]  # the state 3 steps on, or the last one
    assert rows["done"].tolist() == [0, 0, 1, 1, 1]


def test_a_window_longer_than_the_episode_gives_the_returns_to_go():
    """Closed form: with n >= T every row is the discounted return to the end, and nothing bootstraps."""
    rng = np.random.default_rng(3)
    r, gamma = rng.standard_normal(7), 0.95
    ep = _episode(list(r))
    rows = episode_rows(50, gamma, ep["columns"], ep["reward"], ep["next_obs"], ep["done"])
    to_go = [sum(gamma ** k * r[t + k] for k in range(len(r) - t)) for t in range(len(r))]
    assert rows["reward"] == pytest.approx(to_go, rel=1e-5)
    assert rows["done"].tolist() == [1.0] * 7 and rows["steps"].tolist() == list(range(7, 0, -1))


def test_one_step_rows_are_the_transitions():
    ep = _episode([1.5, -2.0, 0.25])
    rows = episode_rows(1, 0.9, ep["columns"], ep["reward"], ep["next_obs"], ep["done"])
    for k in ("reward", "next_obs", "done"):
        assert np.array_equal(rows[k], np.asarray(ep[k], np.float32))
    assert rows["steps"].tolist() == [1, 1, 1]


def test_envs_of_different_lengths_do_not_mix():
    """Two envs stepping together, one finishing earlier (then inactive): each env's rows are those
    of its episode alone."""
    gamma, n = 0.8, 2
    long_ep, short_ep = _episode([1, 2, 3, 4]), _episode([10, 20])
    window, got = NStepWindow(n, gamma, 2), []
    for t in range(4):
        envs = np.array([0, 1]) if t < 2 else np.array([0])
        eps = [long_ep, short_ep][:len(envs)]
        rows = window.push(envs, {"obs": np.stack([e["columns"]["obs"][t] for e in eps]) + 100 * envs[:, None]},
                           np.array([e["reward"][t] for e in eps]), np.stack([e["next_obs"][t] for e in eps]),
                           np.array([e["done"][t] for e in eps]))
        if rows is not None:
            got.append(rows)
    assert window.empty()
    obs = np.concatenate([g["obs"][:, 0] for g in got])
    ret = np.concatenate([g["reward"] for g in got])
    by_obs = dict(zip(obs.tolist(), ret.tolist(), strict=True))
    for offset, ep in ((0, long_ep), (100, short_ep)):
        alone = episode_rows(n, gamma, ep["columns"], ep["reward"], ep["next_obs"], ep["done"])
        for o, r in zip(alone["obs"][:, 0] + offset, alone["reward"], strict=True):
            assert by_obs[float(o)] == pytest.approx(float(r))


def _feed(agent, rewards: list[float], action: np.ndarray, applied_action: np.ndarray) -> None:
    t = len(rewards)
    for k in range(t):
        agent.store(Transition(obs=np.full((1, 3), k, np.float32), action=action[k:k + 1],
                               applied_action=applied_action[k:k + 1], reward=np.array([rewards[k]]),
                               next_obs=np.full((1, 3), k + 1, np.float32), done=np.array([k == t - 1]),
                               expert_action=np.array([np.nan]), active=np.array([True])))


def test_ddpg_stores_n_step_rows_and_the_moved_requests_with_them():
    """Four steps, n = 2: four rows, and for the step whose request the projection moved (step 1)
    a second row with the request, the same return and the same next state."""
    agent = make_agent(DDPGConfig(n_step=2, gamma=0.5, hidden=[8]), 3, 22000.0, 1)
    request = np.array([3000.0, 30000.0, 0.0, 10000.0])
    applied = np.array([3000.0, 20000.0, 0.0, 10000.0])  # step 1: asked 30 kW, 20 kW applied
    _feed(agent, [1.0, 2.0, 3.0, 4.0], request, applied)
    r = agent.replay
    n = len(r)
    assert n == 5 and agent.window.empty()
    obs, ret, steps = r.obs[:n, 0], r.reward[:n], r.steps[:n]
    assert sorted(obs.tolist()) == [0, 1, 1, 2, 3]
    expect = {0: 1 + 0.5 * 2, 1: 2 + 0.5 * 3, 2: 3 + 0.5 * 4, 3: 4}
    assert ret == pytest.approx([expect[int(o)] for o in obs])
    assert steps.tolist() == [2 if o < 3 else 1 for o in obs]
    ones = np.flatnonzero(obs == 1)
    assert sorted(r.action[ones].tolist()) == pytest.approx(sorted(agent.amap.to_unit(np.array([20000.0, 30000.0]))))
    assert r.next_obs[ones, 0].tolist() == [3.0, 3.0]


def test_dql_and_the_expert_preload_store_the_same_n_step_returns():
    rewards = [1.0, -1.0, 2.0, 0.5, 3.0]
    ep = _episode(rewards)
    expect = episode_rows(3, 0.9, ep["columns"], ep["reward"], ep["next_obs"], ep["done"])["reward"]
    dql = make_agent(DQLConfig(n_step=3, gamma=0.9, hidden=[8]), 3, 22000.0, 1)
    w = np.full(5, 10000.0)
    _feed(dql, rewards, w, w)
    assert dql.replay.reward[:5] == pytest.approx(expect)
    expert = make_agent(DDPGExpertConfig(n_step=3, gamma=0.9, hidden=[8]), 3, 22000.0, 1)
    expert.preload([{"obs": np.arange(5, dtype=np.float32)[:, None].repeat(3, 1), "action": w, "applied_action": w,
                     "reward": np.asarray(rewards), "next_obs": np.arange(1, 6, dtype=np.float32)[:, None].repeat(3, 1),
                     "done": np.r_[np.zeros(4, bool), True]}])
    assert expert.replay.n_permanent == 5
    assert expert.replay.reward[:5] == pytest.approx(expect)
    assert expert.replay.steps[:5].tolist() == [3, 3, 3, 2, 1]


def test_n_step_must_be_positive():
    with pytest.raises(HevError, match="agent.n_step"):
        DDPGConfig(n_step=0)
