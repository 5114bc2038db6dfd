"""What the training loop needs of an algorithm (`Agent`) and what it hands one per env step
(`Transition`). Stable-Baselines3's split: the loop steps the env and calls the agent; the agent
owns its networks, its replay and its exploration, and says what it stores and how it learns.

Actions are in the env's units: the equivalence action a in [-1, 1] (`env.action=equivalence`,
the default) or the requested engine power in W (`env.action=power`); their names carry no unit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from hevems_cli.configs.train import EXPERT_AGENTS, AgentName
from hevems_cli.errors import HevError


def is_guided(agent_cfg) -> bool:
    """Whether the agent trains from the expert's actions (ddpg_expert, bc: `configs.train.EXPERT_AGENTS`):
    the one place that decides it (the session then builds the expert's actions, `td3.TD3` its guidance)."""
    return AgentName(agent_cfg.name) in EXPERT_AGENTS


def linear_epsilon(progress, start: float, end: float, decay_fraction: float):
    """An exploration probability falling linearly from `start` to `end` over the first
    `decay_fraction` of training (progress in [0, 1]), then `end` (DQL's epsilon-greedy, DDPG's
    epsilon-uniform)."""
    frac = np.clip(progress / max(decay_fraction, 1e-9), 0.0, 1.0)
    return start + (end - start) * frac


class TrainingDivergedError(HevError):
    """A loss became NaN or infinite: training stops (the run is marked FAILED)."""


@dataclass
class Transition:
    """One step of B envs: arrays over all envs, `active` says which took the step."""

    obs: np.ndarray
    action: np.ndarray  # what the agent asked for (the env's action)
    applied_action: np.ndarray  # what the env applied (power actions: projected; equivalence: as asked)
    reward: np.ndarray  # the training signal (shaped when env.shaping is on)
    next_obs: np.ndarray
    done: np.ndarray
    expert_action: np.ndarray  # the expert's action for the step, in the env's units (NaN: none)
    active: np.ndarray


class Agent(Protocol):
    """An algorithm behind `hev train` (TD3 for ddpg / ddpg_expert, DQL, BC)."""

    def act(self, obs: np.ndarray, progress: np.ndarray, rng: np.random.Generator | None,
            expert_action: np.ndarray | None = None, explore: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The env's action [B] and which envs executed the expert's action."""

    def reset_noise(self) -> None:
        """A new round of episodes starts (temporally correlated noise restarts)."""

    def store(self, t: Transition) -> None:
        """Put the step's transitions into the agent's replay (in the agent's action units)."""

    def ready(self) -> bool:
        """Enough transitions stored to start learning."""

    def update(self, rng: np.random.Generator, progress: float) -> dict[str, float]:
        """One gradient update; returns its losses."""

    def state(self) -> dict:
        """Everything to resume exactly: networks, targets, optimisers, replay, noise state."""

    def load_state(self, d: dict) -> None: ...

    def export(self) -> tuple[torch.nn.Module, dict]:
        """The deployed network and what `policy.json` needs to rebuild it (`kind`, action map)."""
