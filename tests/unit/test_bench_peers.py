"""`hev bench peers`: the one-line message without Stable-Baselines3, and (where the optional extra
is installed) a tiny run whose scores agree with an independent evaluation."""

import importlib.util

import numpy as np
import pytest
from typer.testing import CliRunner

from hevems_cli.bench import peers
from hevems_cli.cli import app

HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None


def test_missing_sb3_is_one_line_and_exit_2(monkeypatch):
    monkeypatch.setattr(peers, "sb3", None)
    result = CliRunner().invoke(app, ["bench", "peers", "--quick"])
    assert result.exit_code == 2
    assert result.output.strip() == 'hev bench peers: needs the optional extra: pip install "hevems[peers]"'


def test_discrete_levels_span_the_action_range():
    """Level i of n is u = 2 i / (n - 1) - 1: level 0 is engine off (0 W), the last P_max."""
    env = peers.DiscreteHevEnv.__new__(peers.DiscreteHevEnv)
    env.n = 24
    us = [float(env.action(i)[0]) for i in range(24)]
    assert us[0] == -1.0 and us[-1] == 1.0
    assert np.allclose(np.diff(us), 2.0 / 23)


@pytest.mark.skipif(not HAS_SB3, reason="needs the optional extra .[peers]")
def test_tiny_peer_run_has_the_step_budget_and_a_score():
    """One SB3 DQN episode on UDDS: exactly one cycle of env steps, one greedy evaluation, a row."""
    p = peers.Problem.build(1)
    row = peers.run_peer(p, "DQN", "seed", 1, 0)
    assert row["env_steps"] == p.steps_per_episode()
    assert np.isfinite(row["soc_final"]) and row["wall_s"] > 0


@pytest.mark.skipif(not HAS_SB3, reason="needs the optional extra .[peers]")
def test_greedy_score_of_dp_actions_is_dp():
    """Requesting DP's engine powers step by step scores 0 % from DP and DP's Eq. 10 cost."""
    p = peers.Problem.build(1)
    dp = peers.solve_cached(p.cfg.vehicle, p.td.cycles[0], p.cfg.problem, p.cfg.dp, p.cfg.dp.cache_dir)
    high = float(p.td.pt.pe_max_w)
    it = iter(np.asarray(dp.pe_w, float))

    def act(_obs):
        return np.array([2.0 * np.clip(next(it), 0.0, high) / high - 1.0], np.float32)

    score = peers.greedy_score(p, p.gym_env(), act)
    assert abs(score["gap_to_dp_pct"]) < 0.05
    assert abs(score["cost_vs_dp_pct"]) < 0.05


def test_seed_summary_median_range_and_soc_count():
    """Per method: median and range of the seeds' gaps, the seeds whose SoC ends inside the range."""
    def row(method, seed, gap, soc_ok):
        return {"method": method, "seed": seed, "gap_to_dp_pct": gap, "soc_final": 0.6 if soc_ok else 0.2,
                "soc_in_range": soc_ok, "cost_vs_dp_pct": 10.0 * gap}
    rows = [row("ours ddpg", 0, 26.0, True), row("SB3 DDPG", 0, 12.0, False), row("ours ddpg", 1, 22.0, True),
            row("SB3 DDPG", 1, 12.0, False), row("ours ddpg", 2, 25.0, True), row("SB3 DDPG", 2, 9.0, True)]
    ours, sb3 = peers.seed_summary(rows)
    assert ours["method"] == "ours ddpg" and ours["seeds"] == [0, 1, 2]
    assert (ours["median_gap_pct"], ours["min_gap_pct"], ours["max_gap_pct"]) == (25.0, 22.0, 26.0)
    assert ours["soc_in_range"] == 3 and ours["median_cost_vs_dp_pct"] == 250.0
    assert (sb3["median_gap_pct"], sb3["min_gap_pct"], sb3["soc_in_range"]) == (12.0, 9.0, 1)
