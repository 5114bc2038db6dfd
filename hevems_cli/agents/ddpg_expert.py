"""The seed's expert-guided ("modified") DDPG: DDPG plus four switchable training-only pieces
(SPEC §4), given the expert's engine power for the current step of each env:

  1. epsilon-mixing: with probability eps = expert_eps0 * expert_eps_base^p (p = fraction of
     training done; constant eps0 when expert_eps_decay is false) the executed action is the
     expert's;
  2. exploration noise centred on the expert's action when it is executed (expert_noise_std);
  3. expert transitions preloaded into replay (`preload`, kept, never overwritten;
     expert_preload);
  4. a behaviour-cloning term bc_weight * |pi(s) - u_expert|^2 in the actor loss (optionally
     only where the critic rates the expert's action higher: the Q-filter of Nair et al. 2018).

The deployed policy is the actor alone, exactly as for DDPG.
"""

from __future__ import annotations

import numpy as np
import torch

from hevems_cli.agents.ddpg import DDPG
from hevems_cli.agents.nstep import episode_rows
from hevems_cli.configs.train import DDPGExpertConfig


class DDPGExpert(DDPG):
    cfg: DDPGExpertConfig

    def expert_request_w(self, expert_w: np.ndarray) -> np.ndarray:
        """The expert's engine power as a request: engine off (0 W) is the off band's middle.
        (Equivalence actions: the expert's action as it is.)"""
        if self.equivalence:
            return np.asarray(expert_w, float)
        return np.where(np.asarray(expert_w) <= 0.0, self.off_request_w, expert_w)

    def schedule(self, progress):
        """eps0 * base^p (or eps0 without decay): epsilon-mixing's probability, and the BC weight's scale."""
        c = self.cfg
        return c.expert_eps0 * (c.expert_eps_base ** progress if c.expert_eps_decay else np.ones_like(progress))

    def epsilon(self, progress: np.ndarray) -> np.ndarray:
        if self.cfg.expert_eps0 <= 0.0:
            return np.zeros_like(progress)
        return self.schedule(progress)

    # ---------------------------------------------------------------- 1, 2: acting
    def act(self, obs, progress, rng, expert_w=None, explore=True):
        u = self.greedy_unit(obs)
        b = len(u)
        if not explore:
            return self.to_w(u), np.zeros(b, bool)
        u = self.noisy(u, progress, rng)
        expert_w = np.full(b, np.nan) if expert_w is None else expert_w
        coin = rng.random(b)
        z_e = rng.standard_normal(b)
        from_expert = np.isfinite(expert_w) & (coin < self.epsilon(progress))
        expert_request = self.expert_request_w(np.nan_to_num(expert_w))
        u_e = np.clip(self.to_unit(expert_request) + self.cfg.expert_noise_std * z_e, -1.0, 1.0)
        request = self.to_w(np.where(from_expert, u_e, u))
        if self.cfg.expert_noise_std == 0.0:
            # executed exactly as the expert asked (no round trip through unit actions)
            request = np.where(from_expert, expert_request, request)
        return request, from_expert

    # ---------------------------------------------------------------- 3: preloaded expert replay
    def preload(self, episodes: list[dict]) -> None:
        """Expert episodes (`env.play_open_loop` records of the expert's requests, training signal
        in `reward`) become the replay's permanent rows; call before the first `store`."""
        self.replay = self.new_replay(permanent=sum(len(ep["request_w"]) for ep in episodes))
        for ep in episodes:
            unit, expert = self.stored_unit(ep["request_w"], ep["applied_w"]), self.to_unit(ep["request_w"])
            if self.window is None:
                self.replay.preload(ep["obs"], unit, ep["reward"], ep["next_obs"], ep["done"], expert)
            else:  # the expert's own n-step returns (its rows are the same states, one per step)
                r = episode_rows(self.cfg.n_step, self.cfg.gamma, {"obs": ep["obs"], "action": unit, "expert": expert},
                                 ep["reward"], ep["next_obs"], ep["done"])
                self.replay.preload(r["obs"], r["action"], r["reward"], r["next_obs"], r["done"], r["expert"], r["steps"])

    # ---------------------------------------------------------------- 4: behaviour cloning
    def bc_target(self, expert_w: np.ndarray) -> np.ndarray | None:
        if self.cfg.bc_weight <= 0:
            return None
        return self.to_unit(self.expert_request_w(expert_w))

    def bc_weight(self, progress: float) -> float:
        c = self.cfg
        if c.bc_weight <= 0.0:
            return 0.0
        if c.bc_decay:
            return float(c.bc_weight * (c.expert_eps_base ** progress if c.expert_eps_decay else 1.0))
        return float(c.bc_weight)

    def _actor_loss_extra(self, obs, pi, batch, progress):
        bc_w = self.bc_weight(progress)
        if bc_w <= 0.0:
            return None, 0.0
        expert = torch.as_tensor(batch["expert"])
        has = torch.isfinite(expert)
        u_e = torch.nan_to_num(expert)
        if self.cfg.bc_q_filter:
            with torch.no_grad():
                has &= self.critic(obs, u_e) >= self.critic(obs, pi)
        bc_loss = ((pi - u_e).pow(2) * has).sum() / has.sum().clamp(min=1)
        return bc_w * bc_loss, bc_loss.item()
