"""The training loop, top to bottom: reset -> act -> step -> store -> update (CleanRL's shape).

Per round, `train.num_envs` episodes run at once in the vectorised env (episode e runs training
cycle e mod C). Each env step: the agent acts for every active env, the env (with its shaping
wrapper) projects and applies, the agent stores the transitions, and `agent.updates_per_step`
gradient updates per transition follow once the agent is `ready()`. After each round the
episodes' figures go to the learning curve and the callbacks run (greedy evaluation, progress,
MLflow, checkpoints: `agents.callbacks`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hevems_cli import interrupts
from hevems_cli.agents.base import Agent, TrainingDivergedError, Transition
from hevems_cli.agents.data import TrainingData
from hevems_cli.env.core import ObsSpec


@dataclass
class LoopState:
    episode: int = 0  # episodes finished
    updates: int = 0
    env_steps: int = 0
    credit: float = 0.0  # gradient updates owed (updates_per_step per stored transition)
    wall_s: float = 0.0  # training time so far, all sessions together
    curve: list = field(default_factory=list)  # one dict per episode
    reached: dict = field(default_factory=dict)  # first episode whose greedy gap is within 5 / 3 %
    # the charge-sustaining greedy evaluation with the smallest gap so far: episode, gap, the
    # deployed network's weights (agents.callbacks.GreedyEvaluation; train.deploy=best deploys it)
    best: dict = field(default_factory=dict)
    # the same with the smallest Eq. 10 cost (train.deploy=best_cost deploys it)
    best_cost: dict = field(default_factory=dict)


@dataclass
class Session:
    """What the loop works on; callbacks read it."""

    cfg: object  # TrainConfig
    td: TrainingData
    spec: ObsSpec
    env: object  # VecEnv, or its shaping wrapper
    agent: Agent
    rng: np.random.Generator
    # the expert's action per step of the training set, in the env's units, for agents guided by an expert
    expert_actions: np.ndarray | None = None
    state: LoopState = field(default_factory=LoopState)

    def expert_now(self) -> np.ndarray:
        """The expert's action at each env's current step (NaN without an expert)."""
        if self.expert_actions is None:
            return np.full(self.env.num_envs, np.nan)
        return self.expert_actions[self.env.step_index()]


@dataclass
class RoundStats:
    """Sums over one round's episodes (arrays over the B envs; the first `n` ran)."""

    ep_ids: np.ndarray
    n: int
    soc_start: np.ndarray
    reward: np.ndarray  # the seed's reward (unshaped)
    shaped: np.ndarray  # the training signal
    fuel_g: np.ndarray
    cost_g: np.ndarray
    from_expert: np.ndarray
    steps: np.ndarray
    dead: np.ndarray
    losses: list = field(default_factory=list)

    @classmethod
    def start(cls, ep_ids: np.ndarray, n: int, soc_start: np.ndarray) -> RoundStats:
        b = len(ep_ids)
        return cls(ep_ids, n, soc_start, *(np.zeros(b) for _ in range(6)), np.zeros(b, bool))

    def add(self, env, signal: np.ndarray, fuel_g: np.ndarray, active: np.ndarray, from_expert: np.ndarray) -> None:
        self.reward += env.reward
        self.shaped += np.where(active, signal, 0.0)
        self.fuel_g += fuel_g
        self.cost_g += env.cost_g
        self.from_expert += from_expert & active
        self.steps += active
        self.dead |= env.dead_end

    def rows(self, td: TrainingData, env, state: LoopState) -> list[dict]:
        """One learning-curve row per episode of the round."""
        mean_loss = {k: float(np.mean([x[k] for x in self.losses])) for k in self.losses[0]} if self.losses else {}
        out = []
        for j in range(self.n):
            ref = td.refs[int(self.ep_ids[j] % td.training_set.n_cycles)]
            fuel, soc_n, s0 = self.fuel_g[j], float(env.soc[j]), float(self.soc_start[j])
            out.append({"episode": int(self.ep_ids[j] + 1), "cycle": ref.name, "total_reward": float(self.reward[j]),
                        "shaped_return": float(self.shaped[j]), "cost_g": float(self.cost_g[j]),
                        "fuel_g": float(fuel), "soc_initial": s0, "soc_final": soc_n,
                        "fuel_corrected_g": ref.corrected(fuel, soc_n, s0),
                        "gap_to_dp_pct": ref.gap_pct(fuel, soc_n, s0) if not self.dead[j] else float("nan"),
                        "expert_fraction": float(self.from_expert[j] / max(self.steps[j], 1)),
                        "dead_end": float(self.dead[j]), "wall_s": state.wall_s, "updates": float(state.updates),
                        **mean_loss})
        return out


class Callback:
    """Hooks the loop calls (Stable-Baselines3 style); `before`: episodes finished before the round."""

    def on_start(self, s: Session) -> None: ...

    def on_round_end(self, s: Session, before: int) -> None: ...

    def on_end(self, s: Session, stopped_early: bool) -> None: ...


def train_loop(s: Session, callbacks: Sequence[Callback]) -> bool:
    """Rounds of episodes until `train.episodes`, or until `train.max_wall_s` is spent (checked
    after each round, so every session makes progress; returns True: stopped early)."""
    t = s.cfg.train
    for cb in callbacks:
        cb.on_start(s)
    t_session, wall_before = time.perf_counter(), s.state.wall_s
    stopped_early = False
    while s.state.episode < t.episodes and not stopped_early:
        with interrupts.deferred():  # a SIGTERM waits for the round's end: a whole state to checkpoint
            stats = run_round(s)
            s.state.wall_s = wall_before + time.perf_counter() - t_session
            before = s.state.episode
            s.state.curve.extend(stats.rows(s.td, s.env, s.state))
            s.state.episode += stats.n
            for cb in callbacks:
                cb.on_round_end(s, before)
        if interrupts.pending() is not None:
            for cb in callbacks:
                cb.on_end(s, True)
            interrupts.raise_pending()
        spent = t.max_wall_s is not None and time.perf_counter() - t_session >= t.max_wall_s
        stopped_early = spent and s.state.episode < t.episodes
    if stopped_early:
        s.state.wall_s = wall_before + time.perf_counter() - t_session
    for cb in callbacks:
        cb.on_end(s, stopped_early)
    return stopped_early


def run_round(s: Session) -> RoundStats:
    """One round: `num_envs` episodes (fewer at the end of the budget) from reset to done."""
    t, env, agent = s.cfg.train, s.env, s.agent
    n = min(env.num_envs, t.episodes - s.state.episode)
    ep_ids = s.state.episode + np.arange(env.num_envs)
    progress = ep_ids / t.episodes  # per env, for exploration schedules
    progress_now = float(s.state.episode / t.episodes)  # for the updates of this round
    soc_start = np.full(n, float(s.cfg.problem.soc_initial))
    if t.soc_initial_spread > 0.0:
        soc_start = soc_start + s.rng.uniform(-t.soc_initial_spread, t.soc_initial_spread, n)
    obs = env.reset(ep_ids[:n] % s.td.training_set.n_cycles, soc_start)
    agent.reset_noise()
    stats = RoundStats.start(ep_ids, n, soc_start)
    while env.active.any():
        active = env.active.copy()
        expert_action = s.expert_now()
        action, from_expert = agent.act(obs, progress, s.rng, expert_action)
        next_obs, signal, done, applied_action, fuel_g = env.step(action)
        agent.store(Transition(obs, action, applied_action, signal, next_obs, done, expert_action, active))
        stats.add(env, signal, fuel_g, active, from_expert)
        s.state.env_steps += int(active.sum())
        obs = next_obs
        learn(s, int(active.sum()), progress_now, stats.losses)
    return stats


def learn(s: Session, new_transitions: int, progress: float, losses: list) -> None:
    """`updates_per_step` gradient updates per new transition, once the agent is ready."""
    if not s.agent.ready():
        return
    st = s.state
    st.credit += s.cfg.agent.updates_per_step * new_transitions
    while st.credit >= 1.0:
        info = s.agent.update(s.rng, progress)
        st.credit -= 1.0
        st.updates += 1
        bad = [k for k, v in info.items() if not math.isfinite(v)]
        if bad:
            raise TrainingDivergedError(
                f"{s.cfg.agent.name}: {bad[0]} is {info[bad[0]]} at episode {st.episode + 1}, update "
                f"{st.updates}; lower agent.lr_actor / agent.lr_critic or raise env.reward_scale_g")
        losses.append(info)
