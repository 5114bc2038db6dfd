"""`train(cfg) -> TrainResult`: the pieces of a training run put together.

1. the training data (cycles, DP references, expert actions: `agents.data`);
2. the env (`env.VecEnv`, wrapped for `env.shaping`: `env.shaping`), the agent
   (`agents.registry.make_agent`), ddpg_expert's preloaded expert episodes (`TD3.preload`);
3. a checkpoint's state when resuming (`agents.checkpoint`);
4. the loop (`agents.loop.train_loop`) with the greedy evaluation and progress callbacks plus
   the caller's (the stage adds checkpoints and MLflow metrics);
5. the deployed policy's rollouts and the summary (`agents.results`).

Nothing is written here: `hevems_pipelines.train` writes the policy, curve, trajectories and plots.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import torch

from hevems_cli.agents.base import Agent, TrainingDivergedError, is_guided
from hevems_cli.agents.callbacks import GreedyEvaluation, ProgressBar
from hevems_cli.agents.checkpoint import restore
from hevems_cli.agents.data import TrainingData, build_training_data
from hevems_cli.agents.loop import Callback, LoopState, Session, train_loop
from hevems_cli.agents.policy import Policy
from hevems_cli.agents.registry import make_agent
from hevems_cli.agents.results import policy_rollouts, summarise
from hevems_cli.agents.td3 import TD3
from hevems_cli.configs.train import Deploy, Shaping, TrainConfig
from hevems_cli.env.core import ObsSpec, VecEnv, obs_spec, play_open_loop
from hevems_cli.env.factor_action import action_meta, implied_actions, wrap_action
from hevems_cli.env.features import SDP_FEATURES
from hevems_cli.env.features import configured as configured_sdp
from hevems_cli.env.shaping import shape
from hevems_cli.errors import HevError

__all__ = ["TrainResult", "TrainingDivergedError", "new_session", "train"]


@dataclass
class TrainResult:
    agent: Agent
    spec: ObsSpec
    training_data: TrainingData
    curve: pd.DataFrame  # one row per episode (docs/train.md, "Outputs")
    trajectories: dict[str, pd.DataFrame]  # the deployed policy on each training cycle
    summary: dict
    stopped_early: bool
    policy: Policy  # the deployed network as the policy written and scored (rollouts above)


def _env(cfg: TrainConfig, td: TrainingData, spec: ObsSpec, num_envs: int):
    core = VecEnv(td.pt, td.training_set, spec, cfg.problem, num_envs, cfg.env.reward_scale_g, cfg.env.dead_end_penalty_g)
    return shape(wrap_action(core, cfg.env, td.pt), cfg.env, td.pt, td.refs, cfg.agent.gamma, cfg.problem.soc_ref)


def expert_actions(cfg: TrainConfig, td: TrainingData) -> np.ndarray | None:
    """The expert's actions per step in the agent's action units: its engine powers, or for
    equivalence actions the actions closest to them (`env.factor_action.implied_actions`)."""
    meta = action_meta(cfg.env, td.pt)
    if td.expert_w is None or meta is None:
        return td.expert_w
    d = td.training_set
    return d.per_step([implied_actions(td.pt, st, td.expert_w[s:s + n], cfg.problem, meta)
                       for st, s, n in zip(d.steps, d.start, d.length, strict=True)])


def expert_episodes(cfg: TrainConfig, td: TrainingData, spec: ObsSpec, agent: TD3,
                    expert: np.ndarray) -> list[dict]:
    """One episode per training cycle that executes the expert's actions, with the training signal."""
    env = _env(cfg, td, spec, 1)
    episodes = []
    for c in range(td.training_set.n_cycles):
        expert_c = expert[td.training_set.start[c]:td.training_set.start[c] + td.training_set.length[c]]
        episodes.append(play_open_loop(env, c, agent.amap.expert_action(expert_c)))
    return episodes


def sdp_features(cfg: TrainConfig):
    """The driver model's SDP as `env.features.SdpFeatures` when a feature or the shaping needs it."""
    if cfg.env.shaping != Shaping.sdp and not any(f in SDP_FEATURES for f in cfg.env.features):
        return None
    return configured_sdp(cfg.vehicle, cfg.problem, cfg.env.driver, cfg.env.sdp)


def new_session(cfg: TrainConfig, data: TrainingData | None = None) -> Session:
    """Data, env, agent and RNG of a fresh run (seeded: the same cfg gives the same session)."""
    torch.set_num_threads(max(1, int(cfg.train.threads)))
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    guided = is_guided(cfg.agent)
    td = data if data is not None else build_training_data(cfg, need_expert=guided)
    if guided and td.expert_w is None:
        raise HevError(f"agent={cfg.agent.name} needs expert actions (expert=dp, expert=logged or expert=sdp)")
    sdp = sdp_features(cfg)
    if sdp is not None:
        td = dataclasses.replace(td, training_set=td.training_set.with_sdp(sdp))
    spec = obs_spec(cfg.env, cfg.problem.soc_ref, sdp)
    num_envs = max(1, min(int(cfg.train.num_envs), int(cfg.train.episodes)))
    env = _env(cfg, td, spec, num_envs)
    agent = make_agent(cfg.agent, spec.dim, td.pt.pe_max_w, num_envs, action_meta(cfg.env, td.pt) is not None)
    expert = expert_actions(cfg, td) if guided else None
    if guided and getattr(cfg.agent, "expert_preload", False):  # ddpg_expert's switch (bc has none)
        agent.preload(expert_episodes(cfg, td, spec, agent, expert))
    return Session(cfg, td, spec, env, agent, rng, expert)


def train(cfg: TrainConfig, callbacks: Sequence[Callback] = (), data: TrainingData | None = None,
          checkpoint: dict | None = None) -> TrainResult:
    """Train `cfg.agent` on the training cycles (continuing `checkpoint`, a loaded
    `agents.checkpoint.load_checkpoint`, when given)."""
    s = new_session(cfg, data)
    if checkpoint is not None:
        restore(checkpoint, s.agent, s.rng)
        s.state = LoopState(**checkpoint["loop"])
        print(f"hev train: resuming {checkpoint['path']} at episode {s.state.episode}")
    stopped_early = train_loop(s, [GreedyEvaluation(), ProgressBar(), *callbacks])
    deployed = s.state.episode
    chosen = {Deploy.best: s.state.best, Deploy.best_cost: s.state.best_cost}.get(cfg.train.deploy)
    if chosen:
        # after the loop's last checkpoint (which keeps the last weights, to resume from): the
        # deployed network, and so the policy written and its rollouts, become the best evaluation's
        s.agent.export()[0].load_state_dict(chosen["weights"])
        deployed = chosen["episode"]
    policy = Policy.from_agent(s.agent, str(cfg.agent.name), list(cfg.agent.hidden), s.spec,
                               action_meta(cfg.env, s.td.pt))
    rows, trajectories = policy_rollouts(cfg, s.td, policy)
    summary = summarise(cfg, s.td, s.state, rows, stopped_early, deployed)
    return TrainResult(s.agent, s.spec, s.td, pd.DataFrame(s.state.curve), trajectories, summary, stopped_early,
                       policy)
