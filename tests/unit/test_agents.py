"""The agents' parts, in process and without training runs: the protocol the loop relies on,
the losses and targets by hand, exploration schedules, action maps. (Agents trained on a tiny
problem against brute force and DP: tests/integration/test_agents_training.py.)"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hevems_cli.agents.action_map import ActionMap
from hevems_cli.agents.base import Transition
from hevems_cli.agents.registry import make_agent
from hevems_cli.agents.replay import ReplaySamples
from hevems_cli.configs import compose_typed
from hevems_cli.configs.train import (
    BCConfig,
    DDPGConfig,
    DDPGExpertConfig,
    DQLConfig,
)
from hevems_cli.errors import HevError

AGENT_CONFIGS = {"ddpg": DDPGConfig, "ddpg_expert": DDPGExpertConfig, "dql": DQLConfig, "bc": BCConfig}


@pytest.mark.parametrize("name", list(AGENT_CONFIGS))
def test_every_agent_stores_what_it_acted_and_learns_from_its_own_replay(name):
    """The protocol the loop relies on, per agent: act -> store -> ready -> update -> state/export,
    including steps whose request the env moved (DQL stores the level it asked for)."""
    cfg = AGENT_CONFIGS[name](hidden=[8], batch_size=4, learning_starts=4, memory_size=50)
    agent = make_agent(cfg, 3, 22000.0, 2)
    for method in ("act", "reset_noise", "store", "ready", "update", "state", "load_state", "export"):
        assert callable(getattr(agent, method)), method
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(2, 3))
    requests = []
    for _ in range(3):
        request, _ = agent.act(obs, np.zeros(2), rng, np.array([8000.0, 0.0]))
        applied = np.clip(request, 0.0, 15000.0)  # the env's projection moved requests above 15 kW
        agent.store(Transition(obs, request, applied, -np.ones(2), obs, np.zeros(2, bool), np.array([8000.0, 0.0]),
                               np.array([True, True])))
        requests.append(request)
    assert agent.ready() and len(agent.replay) >= 6
    if name == "dql":  # one row per step, the index of the level requested (not of the applied power)
        asked = np.concatenate(requests)
        assert len(agent.replay) == 6
        assert np.array_equal(agent.levels[agent.replay.action[:6].astype(int)], asked)
    losses = agent.update(rng, 0.5)
    assert all(np.isfinite(v) for v in losses.values())
    net, meta = agent.export()
    assert meta["kind"] == ("q" if name == "dql" else "actor") and isinstance(net, torch.nn.Module)
    other = make_agent(cfg, 3, 22000.0, 2)
    other.load_state(agent.state())
    assert np.array_equal(other.act(obs, np.zeros(2), None, explore=False)[0], agent.act(obs, np.zeros(2), None,
                                                                                         explore=False)[0])


def test_an_agent_schema_refuses_another_agents_name():
    with pytest.raises(HevError, match="agent.name"):
        DDPGConfig(name="dql")


@pytest.mark.parametrize("loss", ["mse", "huber"])
def test_critic_loss_is_the_chosen_function_of_the_td_error(loss):
    """Every replay row the same (obs 0, u 0, reward 5, terminal): the TD error is 5 - Q(0, 0) in each
    row, so the reported loss is that error squared (mse) or |error| - 1/2 (Huber, delta 1, beyond 1)."""
    cfg = compose_typed("train", ["agent=ddpg", f"agent.critic_loss={loss}", "agent.hidden=[8]",
                                  "agent.batch_size=16", "agent.learning_starts=16"]).agent
    agent = make_agent(cfg, 3, 22000.0, 1)
    n = 32
    agent.replay.add(np.zeros((n, 3), np.float32), np.zeros(n), np.full(n, 5.0), np.zeros((n, 3), np.float32),
                     np.ones(n))
    with torch.no_grad():
        td = 5.0 - float(agent.critic(torch.zeros(1, 3), torch.zeros(1))[0])
    assert abs(td) > 1.0  # beyond the Huber loss's quadratic part
    info = agent.update(np.random.default_rng(0), 0.0)
    expect = td ** 2 if loss == "mse" else abs(td) - 0.5
    assert info["critic_loss"] == pytest.approx(expect, rel=1e-5)


@pytest.mark.parametrize("guided", [False, True])
def test_the_actor_step_leaves_the_critics_gradients_and_flags_as_the_critic_step_left_them(guided):
    """The critic is frozen during the actor step: after an update its `.grad`s are still those of
    the critic loss (not the actor's loss added to them) and every critic weight requires grad again."""
    cfg = (DDPGExpertConfig if guided else DDPGConfig)(hidden=[8], batch_size=16, learning_starts=16)
    agent = make_agent(cfg, 3, 22000.0, 1)
    rng = np.random.default_rng(0)
    n = 32
    agent.replay.add(rng.normal(size=(n, 3)), rng.uniform(-1, 1, n), -rng.random(n), rng.normal(size=(n, 3)),
                     np.zeros(n), rng.uniform(-1, 1, n))
    after_critic_step = []
    critic_step = agent._critic_step

    def spy(*args):
        td = critic_step(*args)
        after_critic_step[:] = [p.grad.clone() for p in agent.critic.parameters()]
        return td

    agent._critic_step = spy
    before = [p.detach().clone() for p in agent.actor.parameters()]
    agent.update(rng, 0.5)
    assert not all(torch.equal(a, b) for a, b in zip(before, agent.actor.parameters(), strict=True))  # it did step
    for p, g in zip(agent.critic.parameters(), after_critic_step, strict=True):
        assert p.requires_grad and torch.equal(p.grad, g)


def test_ddpg_td3_and_ddpg_expert_are_settings_of_one_algorithm():
    """One class behind agent=ddpg and agent=ddpg_expert; TD3 is ddpg's switches; only the
    expert-guided agents (`is_guided`, one place) carry the expert guidance."""
    from hevems_cli.agents.base import is_guided
    from hevems_cli.agents.td3 import TD3

    plain = make_agent(DDPGConfig(hidden=[8]), 3, 22000.0, 1)
    td3 = make_agent(DDPGConfig(hidden=[8], twin_critics=True, target_noise_std=0.2, policy_delay=2), 3, 22000.0, 1)
    guided = make_agent(DDPGExpertConfig(hidden=[8]), 3, 22000.0, 1)
    assert type(plain) is type(td3) is type(guided) is TD3
    assert plain.guide is None and td3.guide is None and guided.guide is not None
    assert plain.critic2 is None and td3.critic2 is not None
    assert [is_guided(c()) for c in (DDPGConfig, DDPGExpertConfig, DQLConfig, BCConfig)] == [False, True, False, True]


def test_state_dict_keys_keep_the_policy_and_checkpoint_format():
    """The key names policies (`policy/actor.pt`) and checkpoints written before the agents were
    split by job hold: old files load only while these stay."""
    actor = make_agent(DDPGConfig(hidden=[8]), 3, 22000.0, 1)
    assert list(actor.actor.state_dict()) == ["action_low_w", "action_high_w", "p_on_min_w", "u_on",
                                              "net.0.weight", "net.0.bias", "net.2.weight", "net.2.bias"]
    assert sorted(actor.state()) == ["actor", "actor_opt", "actor_target", "critic", "critic_opt", "critic_target",
                                     "n_updates", "ou_state", "replay"]
    twin = make_agent(DDPGConfig(hidden=[8], twin_critics=True), 3, 22000.0, 1)
    assert {"critic2", "critic2_target"} <= set(twin.state())
    dql = make_agent(DQLConfig(hidden=[8]), 3, 22000.0, 1)
    assert list(dql.q.state_dict()) == ["levels_w", "net.0.weight", "net.0.bias", "net.2.weight", "net.2.bias"]
    assert sorted(dql.state()) == ["n_updates", "opt", "q", "q_target", "replay"]
    bc = make_agent(BCConfig(hidden=[8]), 3, 22000.0, 1)
    assert sorted(bc.state()) == ["actor", "actor_opt", "replay"]


class _TwoPeakCritic(torch.nn.Module):
    """Q(s, u) with a local peak at u = 0.5 (height 1) and the global one at u = -1 (height
    1 - 2.25 + 3 = 1.75), a valley between them: the shape of "engine off" vs the efficient powers."""

    def forward(self, obs, u):
        return 1.0 - (u - 0.5).pow(2) + 3.0 * torch.exp(-(u + 1.0).pow(2) / 0.02)


def test_policy_loss_pulls_to_the_best_grid_action_where_it_beats_the_actor():
    """Hand calculation: the grid of 16 on [-1, 1] has u = -1 as its best point under the two-peak
    critic; an actor at the local peak 0.5 is pulled by (0.5 + 1)^2, one at -1 keeps -Q(-1) =
    -1.75; without the search the loss is -Q for both."""
    obs = torch.zeros(2, 3)
    pi = torch.tensor([0.5, -1.0])
    q = _TwoPeakCritic()(obs, pi)
    agent = make_agent(DDPGConfig(action_search=16), 3, 22000.0, 1)
    agent.critic = _TwoPeakCritic()
    assert agent._policy_loss(obs, pi).item() == pytest.approx((1.5 ** 2 - q[1].item()) / 2, rel=1e-5)
    plain = make_agent(DDPGConfig(action_search=0), 3, 22000.0, 1)
    plain.critic = _TwoPeakCritic()
    assert plain._policy_loss(obs, pi).item() == pytest.approx(-q.mean().item(), rel=1e-5)


def test_action_search_moves_a_stuck_actor_to_the_critics_better_peak():
    """With the critic fixed (no critic steps: lr 0 is not allowed, so its parameters are frozen by
    replacing it), the policy gradient alone keeps an actor started at the local peak there; with
    the search it ends at the global peak u = -1."""
    finals = {}
    for k in (0, 16):
        torch.manual_seed(0)
        agent = make_agent(DDPGConfig(action_search=k, hidden=[16], lr_actor=1e-2), 3, 22000.0, 1)
        agent.critic = _TwoPeakCritic()
        with torch.no_grad():  # start the actor at u = 0.5 everywhere
            last = agent.actor.net[-1]
            last.weight.zero_()
            last.bias.fill_(float(np.arctanh(0.5 * np.tanh(2.5))))
        obs = torch.zeros(64, 3)
        for _ in range(300):
            pre = agent.actor.net(obs).squeeze(-1)
            pi = torch.tanh(pre) / float(np.tanh(2.5))
            loss = agent._policy_loss(obs, pi)
            agent.actor_opt.zero_grad()
            loss.backward()
            agent.actor_opt.step()
        finals[k] = float(agent.greedy_unit(np.zeros((1, 3), np.float32))[0])
    assert finals[0] == pytest.approx(0.5, abs=0.05)
    assert finals[16] < -0.9


@pytest.mark.parametrize("agent", ["ddpg", "ddpg_expert"])
def test_paper_experiment_executes_the_seeds_action_set_with_an_engine_off_band(agent):
    """experiment=paper: the executed engine powers are the seed's [0, P_max] (every power reachable,
    no gap, the low powers on their sliver included), and "engine off" has a share of the actor's
    range instead of the single point u = -1."""
    cfg = compose_typed("train", ["experiment=paper", f"agent={agent}"])
    a, pe_max_w = cfg.agent, 57000.0
    amap = ActionMap(a.action_low_w, pe_max_w, a.p_on_min_w, a.low_power_share)
    executed = np.maximum(amap.to_action(np.linspace(-1.0, 1.0, 2000001)), 0.0)  # requests <= 0 run the engine off
    assert executed.min() == 0.0 and executed.max() == pytest.approx(pe_max_w)
    assert np.diff(np.unique(executed)).max() < 10.0  # no gap: consecutive powers 10 W apart at most
    assert amap.u_on > -0.95  # off covers more than 2.5 % of the unit range
    assert (a.gamma, a.memory_size, a.batch_size, a.lr_critic, a.lr_actor) == (0.95, 2000, 64, 1e-3, 1e-3)


def _constant_net(net: torch.nn.Sequential, value: float, action_weight: float = 0.0) -> None:
    """A critic or actor net whose output is `value` (+ action_weight * its last input, the action)."""
    with torch.no_grad():
        for m in net:
            if isinstance(m, torch.nn.Linear):
                m.weight.zero_()
                m.bias.zero_()
        net[-1].bias.fill_(value)
        if action_weight:  # a linear path from the action input through the ReLU layers
            first = net[0]
            first.weight[0, -1] = 1.0
            first.bias[0] = 2.0  # keeps the ReLU open for u in [-1, 1]
            for m in list(net)[2:-1]:
                if isinstance(m, torch.nn.Linear):
                    m.weight[0, 0] = 1.0
            net[-1].weight[0, 0] = action_weight
            net[-1].bias.fill_(value - 2.0 * action_weight)


def _handmade_batch(reward: list[float], done: list[float], steps: list[float] | None = None) -> ReplaySamples:
    n = len(reward)
    return ReplaySamples(obs=np.zeros((n, 3), np.float32), action=np.zeros(n, np.float32),
                         reward=np.asarray(reward, np.float32), next_obs=np.zeros((n, 3), np.float32),
                         done=np.asarray(done, np.float32), expert=np.full(n, np.nan, np.float32),
                         steps=np.asarray(steps if steps is not None else [1.0] * n, np.float32),
                         rows=np.arange(n), weights=np.ones(n, np.float32))


def test_n_step_target_discounts_by_the_steps_a_row_spans():
    """Hand calculation (agents.nstep): target critic fixed at 4, critic at 0: a row spanning m steps
    has the TD error R + gamma^m (1 - done) 4."""
    agent = make_agent(DDPGConfig(n_step=3, gamma=0.5, hidden=[8]), 3, 22000.0, 1)
    _constant_net(agent.critic.net, 0.0)
    _constant_net(agent.critic_target.net, 4.0)
    td = agent._critic_step(torch.zeros(3, 3), _handmade_batch([1.0, 1.0, 1.0], [0.0, 0.0, 1.0], [3.0, 1.0, 2.0]))
    assert td.detach().numpy() == pytest.approx([1 + 0.125 * 4, 1 + 0.5 * 4, 1.0])


def test_twin_critics_bootstrap_from_the_smaller_target():
    """Hand calculation (TD3's clipped double Q): target critics fixed at 1 and 3, critics at 0:
    the TD error is r + gamma * min(1, 3) where the episode goes on, r where it ends."""
    agent = make_agent(DDPGConfig(twin_critics=True, gamma=0.5, hidden=[8]), 3, 22000.0, 1)
    for net, v in ((agent.critic.net, 0.0), (agent.critic2.net, 0.0), (agent.critic_target.net, 1.0),
                   (agent.critic2_target.net, 3.0)):
        _constant_net(net, v)
    td = agent._critic_step(torch.zeros(2, 3), _handmade_batch([-2.0, -2.0], [0.0, 1.0]))
    assert td.detach().numpy() == pytest.approx([-2.0 + 0.5 * 1.0, -2.0])
    single = make_agent(DDPGConfig(gamma=0.5, hidden=[8]), 3, 22000.0, 1)
    _constant_net(single.critic.net, 0.0)
    _constant_net(single.critic_target.net, 3.0)
    assert single._critic_step(torch.zeros(1, 3), _handmade_batch([-2.0], [0.0])).item() \
        == pytest.approx(-2.0 + 0.5 * 3.0)


def test_target_policy_noise_is_clipped():
    """The target critic is Q'(s', u) = u and the target actor gives 0: with noise far larger than
    the clip, every smoothed target action is -clip or +clip, so every TD error is r +- gamma * clip."""
    torch.manual_seed(0)
    agent = make_agent(DDPGConfig(target_noise_std=100.0, target_noise_clip=0.3, gamma=0.5, hidden=[8]), 3, 22000.0, 1)
    _constant_net(agent.critic.net, 0.0)
    _constant_net(agent.actor_target.net, 0.0)
    _constant_net(agent.critic_target.net, 0.0, action_weight=1.0)
    assert agent.critic_target(torch.zeros(3, 3), torch.tensor([-1.0, 0.2, 1.0])).detach().numpy() == pytest.approx([-1.0, 0.2, 1.0])
    td = agent._critic_step(torch.zeros(256, 3), _handmade_batch([-1.0] * 256, [0.0] * 256))
    off = np.abs(td.detach().numpy() + 1.0)
    assert off == pytest.approx(np.full(256, 0.5 * 0.3), abs=1e-5)


def test_policy_delay_updates_the_actor_every_other_update():
    rng = np.random.default_rng(0)
    agent = make_agent(DDPGConfig(policy_delay=2, hidden=[8], learning_starts=8, batch_size=8), 3, 22000.0, 1)
    n = 32
    agent.replay.add(rng.standard_normal((n, 3)).astype(np.float32), rng.uniform(-1, 1, n), rng.standard_normal(n),
                     rng.standard_normal((n, 3)).astype(np.float32), np.zeros(n))
    changed = []
    for _ in range(4):
        before = [p.detach().clone() for p in agent.actor.parameters()]
        agent.update(rng, 0.0)
        changed.append(any(not torch.equal(b, p) for b, p in zip(before, agent.actor.parameters(), strict=True)))
    assert changed == [False, True, False, True]


def test_uniform_exploration_follows_its_schedule_and_is_off_by_default():
    """eps = 1: the executed unit action does not depend on the actor's (the same draws for two
    actors); eps = 0 (the default): exactly the Gaussian noise of before, draw for draw; in between
    the share of actions replaced is eps (binomial, 20 000 draws: 6 sigma is 0.021 at eps 0.5)."""
    off = make_agent(DDPGConfig(noise_std=0.1, noise_std_final=0.1, hidden=[8]), 3, 22000.0, 1)
    on = make_agent(DDPGConfig(noise_std=0.1, noise_std_final=0.1, hidden=[8], uniform_eps_start=1.0,
                               uniform_eps_end=0.0, uniform_eps_decay_fraction=0.5), 3, 22000.0, 1)
    n = 20000
    u_a, u_b = np.full(n, -0.5), np.full(n, 0.7)
    start = np.zeros(n)
    a = on.noisy(u_a, start, np.random.default_rng(1))
    b = on.noisy(u_b, start, np.random.default_rng(1))
    assert np.array_equal(a, b) and a.min() >= -1.0 and a.max() <= 1.0
    z = np.random.default_rng(2).standard_normal(n)
    assert np.array_equal(off.noisy(u_a, start, np.random.default_rng(2)), np.clip(u_a + 0.1 * z, -1.0, 1.0))
    # progress 0.25 of a decay over 0.5: eps = 0.5; from progress 0.5 on: eps_end = 0, no replacement
    gauss = np.clip(u_a + 0.1 * np.random.default_rng(3).standard_normal(n), -1.0, 1.0)
    half = on.noisy(u_a, np.full(n, 0.25), np.random.default_rng(3))
    assert np.mean(half != gauss) == pytest.approx(0.5, abs=0.021)
    assert np.array_equal(on.noisy(u_a, np.full(n, 0.75), np.random.default_rng(3)), gauss)
    with pytest.raises(HevError, match="uniform_eps_start"):
        DDPGConfig(uniform_eps_start=1.5)


def test_a_low_power_sliver_keeps_every_power_requestable_on_a_share_of_the_range():
    """low_power_share s > 0: every power of [low, high] round-trips (the gap's powers included),
    the map is continuous and non-decreasing, powers in (0, p_on] take s of the engine-on unit
    range, the actor's torch map agrees with ActionMap, and s = 0 is the gap of before."""
    low, high, p_on, s = -6000.0, 57000.0, 5000.0, 0.02
    amap = ActionMap(low, high, p_on, s)
    w = np.linspace(low, high, 6301)
    assert np.allclose(amap.to_action(amap.to_unit(w)), w, atol=1e-6)
    u = np.linspace(-1.0, 1.0, 400001)
    p = amap.to_action(u)
    assert np.all(np.diff(p) >= 0) and np.abs(np.diff(p)).max() < 20.0  # no jump: steps of 5e-6 in u
    sliver = np.mean((p > 0) & (p <= p_on)) * 2.0  # measure in u
    assert sliver == pytest.approx(s * (1.0 - amap.u_on), abs=1e-4)
    gap = ActionMap(low, high, p_on)
    inside = (w > 0) & (w < p_on)
    assert np.all(gap.to_action(gap.to_unit(w[inside])) == 0.0)  # the gap's powers are asked for as engine off
    assert gap.u_low == gap.u_on and np.allclose(gap.to_action(gap.to_unit(w[w > p_on])), w[w > p_on])
    actor = make_agent(DDPGConfig(p_on_min_w=p_on, low_power_share=s, hidden=[8]), 3, high, 1).actor
    obs = torch.as_tensor(np.random.default_rng(0).standard_normal((512, 3)) * 3.0, dtype=torch.float32)
    with torch.no_grad():
        assert actor.env_action(obs).double().numpy() == pytest.approx(amap.to_action(actor(obs).double().numpy()),
                                                                            abs=0.05)
    with pytest.raises(HevError, match="low_power_share"):
        DDPGConfig(p_on_min_w=0.0, low_power_share=0.02)


def _net_with_grads(seed: int, scale: float):
    from hevems_cli.agents.networks import mlp

    torch.manual_seed(seed)
    net = mlp(3, [32, 32], 1)
    (net(torch.randn(64, 3)) * scale).pow(2).mean().backward()
    return net


@pytest.mark.parametrize("max_norm", [1e-3, 1e6])  # clipped, and left as it is (coefficient 1)
def test_clip_grad_norm_gives_the_bits_of_torchs(max_norm):
    from hevems_cli.agents.networks import clip_grad_norm

    ours, theirs = _net_with_grads(3, 50.0), _net_with_grads(3, 50.0)
    clip_grad_norm(ours.parameters(), max_norm)
    torch.nn.utils.clip_grad_norm_(theirs.parameters(), max_norm)
    for a, b in zip(ours.parameters(), theirs.parameters(), strict=True):
        assert torch.equal(a.grad, b.grad)
    if max_norm < 1.0:  # it did clip: the total norm is now max_norm
        total = torch.linalg.vector_norm(torch.cat([p.grad.flatten() for p in ours.parameters()]))
        assert float(total) == pytest.approx(max_norm, rel=1e-4)


def test_soft_update_is_a_lerp_of_each_parameter_and_refuses_another_shape_of_net():
    import copy

    from hevems_cli.agents.networks import mlp, soft_update

    torch.manual_seed(0)
    net, target = mlp(3, [8, 8], 1), mlp(3, [8, 8], 1)
    expected = copy.deepcopy(target)
    with torch.no_grad():
        for p, tp in zip(net.parameters(), expected.parameters(), strict=True):
            tp.lerp_(p, 0.01)
    soft_update(list(net.parameters()), list(target.parameters()), 0.01)
    for a, b in zip(target.parameters(), expected.parameters(), strict=True):
        assert torch.equal(a, b)
    with pytest.raises(RuntimeError):
        soft_update(list(net.parameters()), list(mlp(3, [8], 1).parameters()), 0.01)
