"""Deep Q-learning (Mnih et al. 2015) over a discretised action.

The Q-network maps the normalised observation to one value per level of the env's action: engine
powers (`env.action=power`: level 0 is engine off, the others evenly spaced on [p_on_min_w,
P_max]) or equivalence actions evenly on [-1, 1] (`env.action=equivalence`). Epsilon-greedy
exploration with epsilon falling linearly from eps_start to eps_end over the first
eps_decay_fraction of training; a target network (soft updates with tau, or a hard copy every
target_update_every updates); double-Q targets by default (van Hasselt et al. 2016).
"""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn as nn

from hevems_cli.agents.base import Transition, linear_epsilon
from hevems_cli.agents.eager_adam import EagerAdam
from hevems_cli.agents.networks import QNetwork, clip_grad_norm, parameter_list, soft_update
from hevems_cli.agents.nstep import NStepWindow, bootstrap_discount
from hevems_cli.agents.replay import ReplayBuffer
from hevems_cli.configs.train import DQLConfig

__all__ = ["DQL", "QNetwork"]


class DQL:
    """Q-network, target network, optimiser and replay of one DQL agent."""

    def __init__(self, cfg: DQLConfig, obs_dim: int, pe_max_w: float, num_envs: int, equivalence: bool = False):
        self.cfg = cfg
        self.equivalence = bool(equivalence)
        # the env's action of each level: equivalence actions a (hevems_cli.env.factor_action) or engine powers (W)
        if self.equivalence:
            self.levels = np.linspace(-1.0, 1.0, cfg.n_actions)
        elif cfg.p_on_min_w > 0.0:
            self.levels = np.concatenate([[0.0], np.linspace(cfg.p_on_min_w, pe_max_w, cfg.n_actions - 1)])
        else:
            self.levels = np.linspace(0.0, pe_max_w, cfg.n_actions)
        self.q = QNetwork(obs_dim, list(cfg.hidden), self.levels)
        self.q_target = copy.deepcopy(self.q)
        # taken once, as the optimiser takes its own: the nets are only loaded in place
        self.q_params, self.q_target_params = parameter_list(self.q), parameter_list(self.q_target)
        self.opt = EagerAdam(self.q_params, lr=cfg.lr_critic, fused=True)
        self.n_updates = 0
        self.replay = ReplayBuffer(obs_dim, cfg.memory_size, 0, cfg.prioritized, cfg.per_alpha, cfg.per_eps)
        self.window = NStepWindow(cfg.n_step, cfg.gamma, num_envs) if cfg.n_step > 1 else None

    def level_index(self, action: np.ndarray) -> np.ndarray:
        """The requested level's index. A projected power between levels has no index of its own:
        the level asked for is the discrete action, its projection the env's (deterministic)
        response; storing the nearest level instead would leave the Q-values of levels that are
        often infeasible (the highest ones) untrained, and the greedy policy then asks for them."""
        return np.abs(np.asarray(action)[:, None] - self.levels[None, :]).argmin(axis=1).astype(float)

    def epsilon(self, progress: np.ndarray) -> np.ndarray:
        c = self.cfg
        return linear_epsilon(progress, c.eps_start, c.eps_end, c.eps_decay_fraction)

    def act(self, obs, progress, rng, expert_action=None, explore=True) -> tuple[np.ndarray, np.ndarray]:
        with torch.no_grad():
            greedy = self.q(torch.as_tensor(obs, dtype=torch.float32)).argmax(dim=-1).numpy()
        b = len(greedy)
        if explore:
            coin = rng.random(b)
            random_level = rng.integers(0, len(self.levels), b)
            greedy = np.where(coin < self.epsilon(progress), random_level, greedy)
        return self.levels[greedy], np.zeros(b, bool)

    def reset_noise(self) -> None:
        pass

    def store(self, t: Transition) -> None:
        m = t.active
        if self.window is not None:
            rows = self.window.push(np.flatnonzero(m), {"obs": t.obs[m], "action": self.level_index(t.action[m])},
                                    t.reward[m], t.next_obs[m], t.done[m])
            if rows is not None:
                self.replay.add(rows["obs"], rows["action"], rows["reward"], rows["next_obs"], rows["done"],
                                steps=rows["steps"])
            return
        self.replay.add(t.obs[m], self.level_index(t.action[m]), t.reward[m], t.next_obs[m], t.done[m])

    def ready(self) -> bool:
        return self.replay.ready(self.cfg)

    def update(self, rng: np.random.Generator, progress: float) -> dict:
        c = self.cfg
        batch = self.replay.sample_annealed(c, rng, progress)
        obs = torch.as_tensor(batch.obs)
        a = torch.as_tensor(batch.action).long()
        next_obs = torch.as_tensor(batch.next_obs)
        with torch.no_grad():
            if c.double_q:  # the online net picks, the target net values
                best = self.q(next_obs).argmax(dim=-1, keepdim=True)
                next_q = self.q_target(next_obs).gather(1, best).squeeze(1)
            else:
                next_q = self.q_target(next_obs).max(dim=-1).values
            target = torch.as_tensor(batch.reward) + bootstrap_discount(c, batch) * next_q
        td = target - self.q(obs).gather(1, a.unsqueeze(1)).squeeze(1)
        loss = (torch.as_tensor(batch.weights) * td.pow(2)).mean()
        self.opt.zero_grad()
        loss.backward()
        if c.grad_clip > 0:
            clip_grad_norm(self.q_params, c.grad_clip)
        self.opt.step()
        self.n_updates += 1
        self._update_target()
        self.replay.update_priorities(batch.rows, td.detach().numpy())
        return {"critic_loss": loss.item()}

    def _update_target(self) -> None:
        """Soft update with tau, or a hard copy every target_update_every updates."""
        c = self.cfg
        if c.target_update_every > 0:
            if self.n_updates % c.target_update_every == 0:
                with torch.no_grad():
                    self.q_target.load_state_dict(self.q.state_dict())
        else:
            soft_update(self.q_params, self.q_target_params, c.tau)

    def state(self) -> dict:
        return {"q": self.q.state_dict(), "q_target": self.q_target.state_dict(), "opt": self.opt.state_dict(),
                "n_updates": self.n_updates, "replay": self.replay.state_dict()}

    def load_state(self, d: dict) -> None:
        self.q.load_state_dict(d["q"])
        self.q_target.load_state_dict(d["q_target"])
        self.opt.load_state_dict(d["opt"])
        self.n_updates = int(d["n_updates"])
        self.replay.load_state_dict(d["replay"])

    def export(self) -> tuple[nn.Module, dict]:
        return self.q, {"kind": "q", "levels_w": [float(x) for x in self.levels]}  # the policy format's key
