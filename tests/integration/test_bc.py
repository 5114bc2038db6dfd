"""agent=bc: behaviour cloning of the expert, in DDPG's action space. Its training episodes are
the expert's (DP's fuel reproduced), its labels are ddpg_expert's behaviour-cloning targets, and
its actor reaches the expert's actions on the training states where the network can represent
them exactly."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hevems_cli.agents.base import Transition
from hevems_cli.agents.registry import is_guided, make_agent
from hevems_cli.configs import compose_typed
from hevems_cli.configs.train import BCConfig, DDPGConfig, DDPGExpertConfig


def test_bc_labels_are_ddpg_expert_bc_targets_in_the_same_action_space():
    """Power actions with an engine-off band: the stored label of each state is the unit action
    ddpg_expert's BC term uses for the same expert power (engine off: the off band's middle)."""
    bc = make_agent(BCConfig(hidden=[8], batch_size=4, learning_starts=4), 3, 57000.0, 4)
    ref = make_agent(DDPGExpertConfig(hidden=[8]), 3, 57000.0, 4)
    assert is_guided(bc.cfg) and is_guided(ref.cfg) and not is_guided(DDPGConfig())
    expert = np.array([0.0, 6000.0, 20000.0, 57000.0])
    obs = np.arange(12.0).reshape(4, 3)
    request, from_expert = bc.act(obs, np.zeros(4), np.random.default_rng(0), expert)
    assert from_expert.all() and np.array_equal(request, ref.amap.expert_action(expert))
    bc.store(Transition(obs, request, request, np.zeros(4), obs, np.zeros(4, bool), expert, np.ones(4, bool)))
    assert np.allclose(bc.replay.expert[:4], ref.guide.bc_target(expert), atol=1e-6)
    # greedy: the actor alone, never the expert
    greedy, used = bc.act(obs, np.zeros(4), None, expert, explore=False)
    assert not used.any() and np.allclose(greedy, bc.amap.to_action(bc.greedy_unit(obs)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bc_reaches_the_expert_on_states_its_network_can_interpolate(seed):
    """K = 8 distinct states, hidden width 64 >= K: a ReLU network of that width interpolates any
    K labels exactly (the regression's minimum is 0), so after training every state's action is
    the expert's. The tolerance, 0.05 of the unit range [-1, 1] (2.5 %), was set before the run;
    it holds for every seed (a probe over 5 seeds was within 1e-5 after 500 updates; 1000 here)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny matrices: a second thread only waits (10x slower on a busy machine)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    k = 8
    bc = make_agent(BCConfig(hidden=[64, 64], batch_size=64, learning_starts=0), 3, 57000.0, k, equivalence=True)
    obs = rng.normal(size=(k, 3))
    expert = rng.uniform(-0.9, 0.9, k)  # equivalence actions: the unit action itself
    bc.store(Transition(obs, expert, expert, np.zeros(k), obs, np.zeros(k, bool), expert, np.ones(k, bool)))
    try:
        losses = [bc.update(rng, 0.0)["bc_loss"] for _ in range(1000)]
    finally:
        torch.set_num_threads(threads)
    assert np.max(np.abs(bc.greedy_unit(obs) - expert)) <= 0.05
    assert np.mean(losses[-100:]) < np.mean(losses[:100])


def test_bc_training_episodes_are_dps(workdir):
    """Power actions from SoC_0 without spread: every training step executes DP's power, so each
    training episode's fuel is DP's; the labels are DP's powers as unit actions."""
    from hevems_cli.agents.trainer import train
    from hevems_cli.cycles import Cycle
    from hevems_cli.dp import solve_cached

    cfg = compose_typed("train", ["experiment=smoke", "cycle=nycc", "agent=bc", "train.episodes=2",
                                  "train.num_envs=2", "train.soc_initial_spread=0", "tracking.enabled=false",
                                  "train.plots=false", "env.action=power"])
    r = train(cfg)
    dp = solve_cached(cfg.vehicle, Cycle.standard("nycc"), cfg.problem, cfg.dp, cfg.dp.cache_dir)
    assert (r.curve["expert_fraction"] == 1.0).all()
    assert r.curve["fuel_g"].to_numpy() == pytest.approx(dp.figures["fuel_g"], rel=1e-12, abs=0.0)
    n = len(r.training_data.expert_w)
    labels = r.agent.amap.to_unit(r.agent.amap.expert_action(r.training_data.expert_w))
    stored = r.agent.replay.expert[:2 * n].reshape(n, 2)  # the two envs' rows, step by step
    assert np.allclose(stored, labels[:, None], atol=1e-6)
    assert r.summary["episodes"] == 2 and np.isfinite(r.summary["gap_to_dp_pct"])
