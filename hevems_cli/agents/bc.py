"""Behaviour cloning of the expert (`agent=bc`): the reference point for expert guidance
(issue 10, item 5). The actor is DDPG's (`networks.Actor`, the same `ActionMap`, the same action space:
engine power, or the equivalence action under `env.action=equivalence`) and regresses the expert's
action for the state: |pi(s) - u_expert|^2, nothing else (no critic, no reward).

Plain BC, not DAgger: in training every env executes the expert's action (DP's power, or under
equivalence actions the implied action of `env.factor_action.implied_actions`), so the states are
the expert's own (from SoC_0 + the episode's spread); the replay keeps (state, expert action).
The deployed policy is the actor alone, as for DDPG: `hev eval` and `hev export` treat it the same.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn

from hevems_cli.agents.action_map import ActionMap
from hevems_cli.agents.base import Transition
from hevems_cli.agents.eager_adam import EagerAdam
from hevems_cli.agents.networks import Actor, clip_grad_norm, parameter_list, saturation_penalty, squash
from hevems_cli.agents.replay import ReplayBuffer
from hevems_cli.configs.train import BCConfig


class BC:
    """Actor, optimiser and replay of (state, expert action) pairs."""

    def __init__(self, cfg: BCConfig, obs_dim: int, pe_max_w: float, num_envs: int, equivalence: bool = False):
        self.cfg = cfg
        self.equivalence = bool(equivalence)
        self.amap = a = ActionMap.for_agent(cfg, pe_max_w, equivalence)  # as td3.TD3's
        self.actor = Actor(obs_dim, list(cfg.hidden), a.low, a.high, a.p_on)
        self.actor_params = parameter_list(self.actor)  # taken once, as the optimiser takes its own
        self.opt = EagerAdam(self.actor_params, lr=cfg.lr_actor)
        self.replay = ReplayBuffer(obs_dim, cfg.memory_size)

    def greedy_unit(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.actor(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(float)

    def act(self, obs, progress, rng, expert_action=None, explore=True) -> tuple[np.ndarray, np.ndarray]:
        """Greedy: the actor. Training: the expert's action wherever there is one."""
        own = self.amap.to_action(self.greedy_unit(obs))
        if not explore or expert_action is None:
            return own, np.zeros(len(own), bool)
        has = np.isfinite(expert_action)
        return np.where(has, self.amap.expert_action(np.nan_to_num(expert_action)), own), has

    def reset_noise(self) -> None:
        pass  # no exploration noise

    def store(self, t: Transition) -> None:
        m = t.active & np.isfinite(t.expert_action)
        target = self.amap.to_unit(self.amap.expert_action(t.expert_action[m]))
        self.replay.add(t.obs[m], target, t.reward[m], t.next_obs[m], t.done[m], target)

    def ready(self) -> bool:
        return self.replay.ready(self.cfg)

    def update(self, rng: np.random.Generator, progress: float) -> dict[str, float]:
        batch = self.replay.sample(self.cfg.batch_size, rng)
        pre = self.actor.net(torch.as_tensor(batch.obs)).squeeze(-1)
        bc_loss = (squash(pre) - torch.as_tensor(batch.expert)).pow(2).mean()
        # TD3's saturation guard: tanh has no gradient left beyond |pre| = SATURATION
        loss = bc_loss + saturation_penalty(pre)
        self.opt.zero_grad()
        loss.backward()
        if self.cfg.grad_clip > 0:
            clip_grad_norm(self.actor_params, self.cfg.grad_clip)
        self.opt.step()
        return {"actor_loss": loss.item(), "bc_loss": bc_loss.item()}

    def state(self) -> dict:
        return {"actor": self.actor.state_dict(), "actor_opt": self.opt.state_dict(),
                "replay": self.replay.state_dict()}

    def load_state(self, d: dict) -> None:
        self.actor.load_state_dict(d["actor"])
        self.opt.load_state_dict(d["actor_opt"])
        self.replay.load_state_dict(d["replay"])

    def export(self) -> tuple[nn.Module, dict]:
        return self.actor, {"kind": "actor", **self.amap.meta()}
