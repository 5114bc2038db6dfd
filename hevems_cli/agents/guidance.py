"""The seed's expert guidance ("modified" DDPG, `agent=ddpg_expert`): four switchable
training-only pieces (SPEC §4) that `td3.TD3` applies when it is guided, given the expert's action
for the current step of each env:

  1. epsilon-mixing: with probability eps = expert_eps0 * expert_eps_base^p (p = fraction of
     training done; constant eps0 when expert_eps_decay is false) the executed action is the
     expert's;
  2. exploration noise centred on the expert's action when it is executed (expert_noise_std);
  3. expert transitions preloaded into replay (`TD3.preload`, kept, never overwritten;
     expert_preload);
  4. a behaviour-cloning term bc_weight * |pi(s) - u_expert|^2 in the actor loss (optionally
     only where the critic rates the expert's action higher: the Q-filter of Nair et al. 2018).

The deployed policy is the actor alone, exactly as without guidance.
"""

from __future__ import annotations

import numpy as np
import torch

from hevems_cli.agents.action_map import ActionMap
from hevems_cli.agents.replay import ReplaySamples
from hevems_cli.configs.train import DDPGExpertConfig


class ExpertGuidance:
    def __init__(self, cfg: DDPGExpertConfig, amap: ActionMap):
        self.cfg, self.amap = cfg, amap

    def schedule(self, progress):
        """eps0 * base^p (or eps0 without decay): epsilon-mixing's probability, and the BC weight's scale."""
        c = self.cfg
        return c.expert_eps0 * (c.expert_eps_base ** progress if c.expert_eps_decay else np.ones_like(progress))

    def epsilon(self, progress: np.ndarray) -> np.ndarray:
        if self.cfg.expert_eps0 <= 0.0:
            return np.zeros_like(progress)
        return self.schedule(progress)

    # ---------------------------------------------------------------- 1, 2: acting
    def mix(self, u: np.ndarray, expert_action: np.ndarray | None, progress: np.ndarray,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """The executed action of each env (the agent's noisy unit action `u`, or with probability
        eps the expert's, with its own noise) and which envs executed the expert's."""
        b = len(u)
        expert_action = np.full(b, np.nan) if expert_action is None else expert_action
        coin = rng.random(b)
        z_e = rng.standard_normal(b)
        from_expert = np.isfinite(expert_action) & (coin < self.epsilon(progress))
        expert_asked = self.amap.expert_action(np.nan_to_num(expert_action))
        u_e = np.clip(self.amap.to_unit(expert_asked) + self.cfg.expert_noise_std * z_e, -1.0, 1.0)
        action = self.amap.to_action(np.where(from_expert, u_e, u))
        if self.cfg.expert_noise_std == 0.0:
            # executed exactly as the expert asked (no round trip through unit actions)
            action = np.where(from_expert, expert_asked, action)
        return action, from_expert

    # ---------------------------------------------------------------- 4: behaviour cloning
    def bc_target(self, expert_action: np.ndarray) -> np.ndarray | None:
        """The expert's unit action for the replay's behaviour-cloning column (None: BC off)."""
        if self.cfg.bc_weight <= 0:
            return None
        return self.amap.to_unit(self.amap.expert_action(expert_action))

    def bc_weight(self, progress: float) -> float:
        c = self.cfg
        if c.bc_weight <= 0.0:
            return 0.0
        if c.bc_decay:
            return float(c.bc_weight * (c.expert_eps_base ** progress if c.expert_eps_decay else 1.0))
        return float(c.bc_weight)

    def bc_term(self, obs: torch.Tensor, pi: torch.Tensor, batch: ReplaySamples, progress: float,
                critic: torch.nn.Module) -> tuple[torch.Tensor | None, float]:
        """The term added to the actor loss and the BC loss for the curve (None, 0 when off)."""
        bc_w = self.bc_weight(progress)
        if bc_w <= 0.0:
            return None, 0.0
        expert = torch.as_tensor(batch.expert)
        has = torch.isfinite(expert)
        u_e = torch.nan_to_num(expert)
        if self.cfg.bc_q_filter:
            with torch.no_grad():
                has &= critic(obs, u_e) >= critic(obs, pi)
        bc_loss = ((pi - u_e).pow(2) * has).sum() / has.sum().clamp(min=1)
        return bc_w * bc_loss, bc_loss.item()
