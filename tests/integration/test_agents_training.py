"""Agents learn something real: a tiny problem whose optimum is known by brute force, DP's fuel
reproduced by ddpg_expert with full epsilon (a DP expert and a logged engine power), the saved
policy behaving like the trained actor. (The agents' units: tests/unit/test_agents.py.)"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from hevems_cli.agents import load_policy
from hevems_cli.agents.data import CycleRef, TrainingData
from hevems_cli.configs import compose_typed
from hevems_cli.configs.common import ProblemConfig, TrackingConfig, VehicleConfig
from hevems_cli.configs.train import (
    AgentConfig,
    DDPGConfig,
    DQLConfig,
    EnvConfig,
    TrainConfig,
    TrainLoopConfig,
)
from hevems_cli.cycles import Cycle
from hevems_cli.env import TrainingSet
from hevems_cli.model import powertrain
from hevems_cli.model.api import prepare_steps, rollout
from hevems_cli.model.build import build_powertrain
from hevems_pipelines.train import train

# A 4-step problem: accelerating from 8 to 12 m/s (13-18 kW at the wheels), an engine of at most
# 22 kW (so every engine power is feasible at every step), SoC_0 = 0.57 below SoC_ref = 0.6 and a
# heavy charge-sustaining weight: charging early pays off, late it does not, so the optimum is an
# interior, time-dependent sequence rather than "engine off" or "full power".
VEHICLE = VehicleConfig(engine_power_max_w=22000.0)
PROBLEM = ProblemConfig(soc_initial=0.57, soc_ref=0.6, delta=3000.0)


@njit(cache=True)
def _all_sequences(pt, vbar, force, pd, dt, levels, soc0, soc_ref, delta):
    """Cost of every sequence of `levels` (no projection: the problem is built so that all are
    feasible; a sequence that is not is reported as +inf)."""
    n, m = vbar.shape[0], levels.shape[0]
    out = np.zeros(powertrain.SPLIT_FIELDS)
    costs = np.empty(m ** n)
    for code in range(m ** n):
        c, soc, cost = code, soc0, 0.0
        for k in range(n):
            j = c % m
            c //= m
            ok, nxt, fuel = powertrain.step_outcome(pt, vbar[k], force[k], pd[k], dt[k], levels[j], soc, out)
            if not ok:
                cost = np.inf
                break
            cost += powertrain.stage_cost(fuel, nxt, soc_ref, delta)
            soc = nxt
        costs[code] = cost
    return costs


@pytest.fixture(scope="module")
def tiny():
    pt = build_powertrain(VEHICLE)
    steps = prepare_steps(pt, Cycle("tiny", np.arange(5.0), np.array([8.0, 9.0, 10.0, 11.0, 12.0])))
    data = TrainingSet.from_steps([steps])
    ref = CycleRef("tiny", float("nan"), float("nan"), PROBLEM.soc_initial, 456.0)
    return pt, steps, TrainingData(pt, data, [], [ref])


def _brute_force(pt, steps, levels):
    costs = _all_sequences(pt, steps.vbar_mps, steps.force_n, steps.p_demand_w, steps.dt_s,
                           np.asarray(levels, float), PROBLEM.soc_initial, PROBLEM.soc_ref, PROBLEM.delta)
    assert np.isfinite(costs).all()
    m = len(levels)
    best = int(np.argmin(costs))
    seq = [levels[(best // m ** k) % m] for k in range(steps.n)]
    return float(costs.min()), float(costs.mean()), seq


def _assert_env_greedy_equals_rollout(out_dir, traj):
    """The greedy evaluation inside training (vectorised env, the agent's own action map) and
    `model.api.rollout` of the loaded policy make the same decisions."""
    import pandas as pd

    last = pd.read_csv(out_dir / "learning_curve.csv").iloc[-1]
    assert last["eval_fuel_g"] == pytest.approx(float(traj["fuel_g"].sum()), rel=1e-12)
    assert last["eval_soc_final"] == float(traj["soc_next"].iloc[-1])


def _cfg(agent: AgentConfig, episodes: int) -> TrainConfig:
    return TrainConfig(
        vehicle=VEHICLE, problem=PROBLEM, tracking=TrackingConfig(enabled=False), seed=0, agent=agent,
        env=EnvConfig(features=["soc", "time_frac"], shaping="none", action="power"),  # brute force over powers
        train=TrainLoopConfig(episodes=episodes, num_envs=8, eval_every=episodes, checkpoint_every=episodes,
                              plots=False, soc_correction="equivalence"),
    )


def test_the_tiny_problem_has_an_interior_time_dependent_optimum(tiny):
    pt, steps, _ = tiny
    best, mean, seq = _brute_force(pt, steps, np.linspace(0.0, 22000.0, 12))
    assert len(set(seq)) > 1 and 0.0 < max(seq) < 30000.0
    assert mean - best > 0.5  # random sequences are clearly worse (g)


def test_dql_reaches_the_brute_force_optimum_of_its_action_set(tiny, tmp_path):
    pt, steps, td = tiny
    agent = DQLConfig(n_actions=7, gamma=1.0, hidden=[32, 32], batch_size=64, memory_size=4000,
                        learning_starts=64, updates_per_step=4.0, eps_decay_fraction=0.6, eps_end=0.0,
                        lr_critic=3e-3, target_update_every=0, tau=0.05, p_on_min_w=0.0)
    best, mean, seq = _brute_force(pt, steps, np.linspace(0.0, 22000.0, 7))
    s = train(_cfg(agent, 320), tmp_path, data=td)
    policy = load_policy(tmp_path)
    traj = rollout(pt, steps, policy.controller(steps), PROBLEM.soc_initial, PROBLEM.soc_ref, PROBLEM.delta)
    cost = float(traj["cost"].sum())
    assert float(traj["fuel_g"].sum()) == s["fuel_g"]  # the policy on disk is the trained one
    _assert_env_greedy_equals_rollout(tmp_path, traj)
    # a priori criterion: at least 90 % of the way from the mean random sequence to the optimum
    assert cost <= best + 0.1 * (mean - best), (cost, best, mean, traj["p_engine_w"].tolist(), seq)


def test_ddpg_ends_closer_to_the_optimum_than_to_a_random_policy_in_the_median_of_five_seeds(tiny, tmp_path):
    """DDPG's continuous actions against the brute-force optimum of a 2 kW grid. One seed's cost
    depends on floating-point order (it differs across machines), so the criterion, fixed before
    looking at seeds 1-4, is on the median of five: the greedy policy's cost lies closer to the
    optimum than to the mean cost of a random sequence, i.e. below their midpoint."""
    pt, steps, td = tiny
    best, mean, _ = _brute_force(pt, steps, np.linspace(0.0, 22000.0, 12))
    costs = []
    for seed in range(5):
        agent = DDPGConfig(gamma=1.0, hidden=[32, 32], batch_size=64, memory_size=4000, learning_starts=64,
                           updates_per_step=4.0, lr_actor=1e-3, lr_critic=1e-3, tau=0.01, action_low_w=-3000.0,
                           action_high_w=22000.0, p_on_min_w=0.0, noise_std=0.3, noise_std_final=0.02)
        cfg = _cfg(agent, 320)
        cfg.seed = seed
        out = tmp_path / f"seed{seed}"
        train(cfg, out, data=td)
        policy = load_policy(out / "policy")
        traj = rollout(pt, steps, policy.controller(steps), PROBLEM.soc_initial, PROBLEM.soc_ref, PROBLEM.delta)
        _assert_env_greedy_equals_rollout(out, traj)
        costs.append(float(traj["cost"].sum()))
    assert float(np.median(costs)) < 0.5 * (best + mean), (costs, best, mean)


def _compose(overrides: list[str]) -> TrainConfig:
    return compose_typed("train", overrides)


def test_ddpg_expert_with_full_epsilon_reproduces_the_dp_fuel(workdir):
    """epsilon_0 = 1 without decay and without noise: every executed action is DP's, so the
    training episode is DP's trajectory: the same fuel and final SoC."""
    from hevems_cli.dp import solve_cached

    cfg = _compose(["experiment=smoke", "cycle=nycc", "agent=ddpg_expert", "expert=dp", "train.episodes=2",
                    "train.num_envs=2", "agent.expert_eps0=1.0", "agent.expert_eps_decay=false",
                    "agent.expert_noise_std=0.0", "train.soc_initial_spread=0", "tracking.enabled=false",
                    "env.action=power"])  # DP's powers executed as they are
    s = train(cfg, workdir / "run")
    dp = solve_cached(cfg.vehicle, Cycle.standard("nycc"), cfg.problem, cfg.dp, cfg.dp.cache_dir)
    import pandas as pd

    curve = pd.read_csv(workdir / "run/learning_curve.csv")
    assert (curve["expert_fraction"] == 1.0).all()
    for _, row in curve.iterrows():
        assert row["fuel_g"] == pytest.approx(dp.figures["fuel_g"], rel=1e-12, abs=0.0)
        assert row["soc_final"] == dp.figures["soc_final"]
        assert row["gap_to_dp_pct"] == pytest.approx(0.0, abs=1e-9)
    assert s["dp_fuel_g"] > 0 and s["episodes"] == 2


def test_ddpg_expert_from_a_logged_engine_power_channel(workdir):
    """expert=logged: a 10 Hz sample trip of the catalog carries p_engine_w; with full epsilon the
    training episode executes the log's per-step power (mean of the step's two samples)."""
    import pandas as pd

    from hevems_cli.catalog import read_catalog
    from hevems_cli.cycles import resolve_cycle
    from hevems_cli.model.api import evaluate_actions

    cat = read_catalog("data/catalog")
    trip = str(cat[cat["source"] == "can10hz"].sort_values("samples")["trip_id"].iloc[0])
    cfg = _compose(["experiment=smoke", f"train.cycles=[{trip}]", "agent=ddpg_expert", "expert=logged",
                    "train.episodes=1", "train.num_envs=1", "agent.expert_eps0=1.0", "agent.expert_eps_decay=false",
                    "agent.expert_noise_std=0.0", "train.soc_initial_spread=0", "tracking.enabled=false",
                    "train.plots=false", "env.action=power"])
    train(cfg, workdir / "run")
    cycle = resolve_cycle(trip, "data/catalog")
    p = pd.read_parquet(cycle.source)["p_engine_w"].to_numpy()
    pt = build_powertrain(cfg.vehicle)
    steps = prepare_steps(pt, cycle)
    ref = evaluate_actions(pt, steps, 0.5 * (p[:-1] + p[1:]), 0.6, 0.6, 500.0)
    row = pd.read_csv(workdir / "run/learning_curve.csv").iloc[0]
    assert row["expert_fraction"] == 1.0
    assert row["fuel_g"] == pytest.approx(float(ref["fuel_g"].sum()), rel=1e-12)
    assert row["soc_final"] == float(ref["soc_next"].iloc[-1])
