"""The equivalence-factor action (`env.action=equivalence`, hevems_cli.env.factor_action).

Checked against independent references: a constant action is constant-lambda ECMS
(`controller=ecms` with k_p = 0, no window), run through `model.api.rollout`; the engine power is
non-decreasing in lambda (a property of any argmin of fuel - lambda dSoC with dSoC increasing in
the engine power: increasing differences, Topkis); the implied expert action reproduces every
expert power that some action on the grid can give (brute force over the grid).
"""

from __future__ import annotations

import numpy as np
import pytest

from hevems_cli.agents.dql import DQL
from hevems_cli.agents.policy import Policy, load_policy, save_policy
from hevems_cli.agents.td3 import TD3
from hevems_cli.configs.common import ProblemConfig
from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.configs.simulate import EcmsConfig
from hevems_cli.configs.train import ActionKind, DDPGConfig, DQLConfig, EnvConfig
from hevems_cli.controllers.ecms import ecms_policy
from hevems_cli.cycles import Cycle
from hevems_cli.dp import solve
from hevems_cli.env.core import TrainingSet, VecEnv, obs_spec
from hevems_cli.env.factor_action import (
    action_meta,
    engine_power_of_action,
    engine_power_w,
    implied_actions,
    wrap_action,
)
from hevems_cli.errors import HevError
from hevems_cli.model.api import prepare_steps, rollout
from hevems_cli.model.powertrain import new_split_buffer

PROBLEM = ProblemConfig()
ENV = EnvConfig(action=ActionKind.equivalence)


@pytest.fixture(scope="module")
def steps(pt):
    return prepare_steps(pt, Cycle.standard("japan_10_15"))


def _episode(pt, steps, policy_a):
    """The wrapped env over `steps` with `policy_a(k, soc) -> a`; (engine powers, fuels, final SoC)."""
    env = wrap_action(VecEnv(pt, TrainingSet.from_steps([steps]), obs_spec(ENV, PROBLEM.soc_ref), PROBLEM, 1), ENV, pt)
    env.reset(np.array([0]))
    engine, fuel = [], []
    while env.active.any():
        a = policy_a(int(env.k[0]), float(env.soc[0]))
        _, _, _, applied, f = env.step(np.array([a]))
        assert applied[0] == pytest.approx(np.clip(a, -1, 1))  # the action is what the agent stores
        engine.append(env.engine_w[0])
        fuel.append(f[0])
    return np.array(engine), np.array(fuel), float(env.soc[0])


@pytest.mark.parametrize("a", [-0.3, 0.0, 0.4])
def test_a_constant_action_is_constant_lambda_ecms(pt, steps, a):
    meta = action_meta(ENV, pt)
    lam = meta["lambda0_g_per_soc"] * (1.0 + ENV.equivalence_span * a)
    ecms = EcmsConfig(lambda0_source="value", lambda0_g_per_soc=lam, k_p=0.0, k_window=0.0, soc_low=0.0,
                      soc_high=1.0, grid_step_w=ENV.equivalence_grid_w)
    ref = rollout(pt, steps, ecms_policy(ecms, pt, steps, PROBLEM), PROBLEM.soc_initial, PROBLEM.soc_ref,
                  PROBLEM.delta)
    engine, fuel, soc_n = _episode(pt, steps, lambda k, soc: a)
    assert np.array_equal(engine, ref["p_engine_w"].to_numpy())
    assert np.array_equal(fuel, ref["fuel_g"].to_numpy())
    assert soc_n == ref["soc_next"].iloc[-1]


def test_engine_power_is_non_decreasing_in_the_price_of_charge(pt, steps):
    meta = action_meta(ENV, pt)
    out = new_split_buffer()
    levels = np.linspace(-1.0, 1.0, 41)
    for k in range(0, steps.n, 7):
        for soc in (0.45, 0.6, 0.75):
            pe = [engine_power_w(pt, steps, k, soc, a, meta, out) for a in levels]
            assert np.all(np.diff(pe) >= 0.0), (k, soc, pe)


def test_implied_actions_reproduce_every_reachable_expert_power(pt, steps):
    meta = action_meta(ENV, pt)
    dp = solve(pt, steps, PROBLEM, DPGridConfig(progress=False, cache=False, plots=False))
    actions = implied_actions(pt, steps, dp.pe_w, PROBLEM, meta)
    soc = dp.soc[:-1]
    out = new_split_buffer()
    grid = np.linspace(-1.0, 1.0, 81)
    reachable = hit = 0
    for k in np.flatnonzero(steps.p_demand_w > 0)[::5]:  # every 5th driving step keeps the test short
        powers = [engine_power_of_action(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k], steps.dt_s[k],
                                         soc[k], a, meta["lambda0_g_per_soc"], meta["span"], meta["grid_step_w"], out)
                  for a in grid]
        if np.min(np.abs(np.array(powers) - dp.pe_w[k])) < 1e-6:
            reachable += 1
            got = engine_power_w(pt, steps, int(k), soc[k], actions[k], meta, out)
            hit += abs(got - dp.pe_w[k]) < 1e-6
    assert reachable > 0
    assert hit == reachable


def test_implied_actions_equal_the_per_level_search(pt, steps):
    """The fast conversion (model evaluated once per grid power) against the definition: every
    level through `engine_power_of_action`, the closest power, the middle of the tied run."""
    meta = action_meta(ENV, pt)
    dp = solve(pt, steps, PROBLEM, DPGridConfig(progress=False, cache=False, plots=False))
    actions = implied_actions(pt, steps, dp.pe_w, PROBLEM, meta)
    soc = dp.soc[:-1]  # the expert's own SoC path: what implied_actions evaluates at
    out = new_split_buffer()
    levels = np.linspace(-1.0, 1.0, 81)
    for k in range(0, steps.n, 3):
        if steps.p_demand_w[k] <= 0:
            assert actions[k] == 0.0
            continue
        d = np.array([abs(engine_power_of_action(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k],
                                                 steps.dt_s[k], soc[k], a, meta["lambda0_g_per_soc"], meta["span"],
                                                 meta["grid_step_w"], out) - dp.pe_w[k]) for a in levels])
        first = int(np.flatnonzero(d < d.min() + 1e-6)[0])
        last = first
        while last + 1 < len(d) and d[last + 1] <= d.min() + 1e-6:
            last += 1
        assert actions[k] == 0.5 * (levels[first] + levels[last]), k


def test_agents_store_equivalence_actions_as_asked():
    ddpg = TD3(DDPGConfig(), 3, 30000.0, 2, equivalence=True)
    request = np.array([-0.7, 0.4])
    assert np.allclose(ddpg.amap.to_action(ddpg.amap.to_unit(request)), request)  # the identity map, no off band
    assert np.allclose(ddpg.stored_unit(request, request), request)
    assert not ddpg.also_requested(request, request).any()
    dql = DQL(DQLConfig(), 3, 30000.0, 2, equivalence=True)
    assert dql.levels[0] == -1.0 and dql.levels[-1] == 1.0


def test_a_saved_equivalence_policy_needs_the_powertrain_and_decides_like_the_env(pt, steps, tmp_path):
    agent = TD3(DDPGConfig(hidden=[8]), obs_spec(ENV, PROBLEM.soc_ref).dim, pt.pe_max_w, 1, equivalence=True)
    spec = obs_spec(ENV, PROBLEM.soc_ref)
    meta = action_meta(ENV, pt)
    save_policy(tmp_path / "policy", agent, "ddpg", [8], spec, {}, meta)
    policy = load_policy(tmp_path / "policy")
    with pytest.raises(HevError, match="powertrain"):
        policy.controller(steps)
    traj = rollout(pt, steps, policy.controller(steps, pt), PROBLEM.soc_initial, PROBLEM.soc_ref, PROBLEM.delta)
    mem = Policy.from_agent(agent, "ddpg", [8], spec, meta)
    engine, _, soc_n = _episode(pt, steps, lambda k, soc: mem.network_action(steps, k, soc))
    assert np.array_equal(traj["p_engine_w"].to_numpy(), engine)
    assert traj["soc_next"].iloc[-1] == soc_n


def test_an_exported_equivalence_policy_outputs_its_action_and_says_how_to_use_it(pt, tmp_path):
    from hevems_cli import export

    spec = obs_spec(ENV, PROBLEM.soc_ref)
    agent = TD3(DDPGConfig(hidden=[8]), spec.dim, pt.pe_max_w, 1, equivalence=True)
    save_policy(tmp_path / "policy", agent, "ddpg", [8], spec, {}, action_meta(ENV, pt))
    policy = load_policy(tmp_path / "policy")
    m = export.export_policy(policy, tmp_path / "out", onnx=False)
    assert m["output"]["name"] == "equivalence_action" and m["output"]["unit"] == "1"
    assert m["output"]["lambda0_g_per_soc"] == pytest.approx(action_meta(ENV, pt)["lambda0_g_per_soc"])
    ts = export.load_torchscript(tmp_path / "out" / "policy.torchscript.pt")
    x = export.probe_features(list(spec.features), 16).astype(np.float32)
    y = export.eager_w(ts, x)
    obs = (x.astype(np.float64) - spec.centre) / spec.scale
    expected = [policy._amap.to_action(float(u)) for u in agent.greedy_unit(obs)]
    assert np.all(np.abs(y) <= 1.0) and np.allclose(y, expected, atol=1e-5)
