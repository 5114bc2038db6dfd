"""DDPG (Lillicrap et al. 2016) and the seed's expert-guided ("modified") DDPG.

The actor maps the normalised observation to u in [-1, 1] (tanh); `ActionMap` turns u into the
requested engine power (its bounds are registered buffers of the actor): an engine-off band
[action_low_w, 0] and the engine-on range [p_on_min_w, action_high_w]. The critic Q(s, u) takes
the same unit action.

`ddpg_expert` is this algorithm plus four switchable training-only pieces (SPEC §4), given the
expert's engine power for the current step of each env:
  1. epsilon-mixing: with probability eps = expert_eps0 * expert_eps_base^p (p = fraction of
     training done; constant eps0 when expert_eps_decay is false) the executed action is the
     expert's;
  2. exploration noise centred on the expert's action when it is executed (expert_noise_std);
  3. expert transitions preloaded into replay (done by the training loop, expert_preload);
  4. a behaviour-cloning term bc_weight * |pi(s) - u_expert|^2 in the actor loss (optionally
     only where the critic rates the expert's action higher: the Q-filter of Nair et al. 2018).
The deployed policy is the actor alone.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn as nn

from hevems_cli.agents.replay import ReplayBuffer


def mlp(n_in: int, hidden: list[int], n_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(n_in, h), nn.ReLU()]
        n_in = h
    layers.append(nn.Linear(n_in, n_out))
    return nn.Sequential(*layers)


class ActionMap:
    """Unit action u in [-1, 1] <-> requested engine power (W), piecewise linear with a gap:

    u in [-1, u_on]  ->  [action_low_w, 0]        engine off (requests <= 0; a band when low < 0)
    u in (u_on, 1]   ->  [p_on_min_w, action_high_w]  engine on

    u_on splits the unit range in proportion to the two power spans. Powers in (0, p_on_min_w)
    cannot be requested (they map to u_on): at such loads the engine's BSFC is poor and DP never
    uses them, and without the gap the critic's valley between "off" and the efficient powers
    traps a deterministic actor.
    """

    def __init__(self, low_w: float, high_w: float, p_on_min_w: float = 0.0):
        if not low_w <= 0.0 <= p_on_min_w < high_w:
            raise ValueError(f"agent.action_low_w <= 0 <= agent.p_on_min_w < action_high_w needed, got "
                             f"{low_w}, {p_on_min_w}, {high_w}")
        self.low_w, self.high_w, self.p_on_w = float(low_w), float(high_w), float(p_on_min_w)
        off_span, on_span = -self.low_w, self.high_w - self.p_on_w
        self.u_on = -1.0 + 2.0 * off_span / (off_span + on_span)
        # the request that stands for "engine off": the middle of the off band (0 without one)
        self.off_request_w = self.low_w / 2.0

    def to_w(self, u):
        u = np.clip(np.asarray(u, float), -1.0, 1.0)
        off = self.low_w + (u + 1.0) / max(self.u_on + 1.0, 1e-12) * (0.0 - self.low_w)
        on = self.p_on_w + (u - self.u_on) / (1.0 - self.u_on) * (self.high_w - self.p_on_w)
        return np.where(u <= self.u_on, off, on)

    def to_unit(self, w):
        w = np.asarray(w, float)
        off = -1.0 + (np.clip(w, self.low_w, 0.0) - self.low_w) / (-self.low_w) * (self.u_on + 1.0) \
            if self.low_w < 0 else np.full(w.shape, -1.0)
        on = self.u_on + (np.clip(w, self.p_on_w, self.high_w) - self.p_on_w) / (self.high_w - self.p_on_w) \
            * (1.0 - self.u_on)
        return np.where(w <= 0.0, off, on)

    def meta(self) -> dict:
        return {"action_low_w": self.low_w, "action_high_w": self.high_w, "p_on_min_w": self.p_on_w}


class Actor(nn.Module):
    def __init__(self, obs_dim: int, hidden: list[int], action_low_w: float, action_high_w: float,
                 p_on_min_w: float = 0.0):
        super().__init__()
        self.net = mlp(obs_dim, hidden, 1)
        amap = ActionMap(action_low_w, action_high_w, p_on_min_w)
        self.register_buffer("action_low_w", torch.tensor(amap.low_w))
        self.register_buffer("action_high_w", torch.tensor(amap.high_w))
        self.register_buffer("p_on_min_w", torch.tensor(amap.p_on_w))
        self.register_buffer("u_on", torch.tensor(amap.u_on))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Unit action u in [-1, 1], shape [B]."""
        return torch.tanh(self.net(obs)).squeeze(-1)

    def engine_power_w(self, obs: torch.Tensor) -> torch.Tensor:
        """The requested engine power (ActionMap in torch, for export)."""
        u = self(obs)
        off = self.action_low_w + (u + 1.0) / (self.u_on + 1.0).clamp(min=1e-12) * (-self.action_low_w)
        on = self.p_on_min_w + (u - self.u_on) / (1.0 - self.u_on) * (self.action_high_w - self.p_on_min_w)
        return torch.where(u <= self.u_on, off, on)


class Critic(nn.Module):
    def __init__(self, obs_dim: int, hidden: list[int]):
        super().__init__()
        self.net = mlp(obs_dim + 1, hidden, 1)

    def forward(self, obs: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, u.unsqueeze(-1)], dim=-1)).squeeze(-1)


class DDPG:
    """One agent: networks, targets, optimisers, noise state. `guided`: the ddpg_expert pieces."""

    def __init__(self, cfg, obs_dim: int, pe_max_w: float, num_envs: int, guided: bool):
        self.cfg, self.guided = cfg, guided
        self.low_w = float(cfg.action_low_w)
        self.high_w = float(cfg.action_high_w if cfg.action_high_w is not None else pe_max_w)
        if self.high_w > pe_max_w + 1e-6:
            raise ValueError(f"agent.action_high_w: {self.high_w} exceeds the engine's P_max ({pe_max_w:.0f} W)")
        self.amap = ActionMap(self.low_w, self.high_w, float(cfg.p_on_min_w))
        self.off_request_w = self.amap.off_request_w
        self.actor = Actor(obs_dim, list(cfg.hidden), self.low_w, self.high_w, float(cfg.p_on_min_w))
        self.critic = Critic(obs_dim, list(cfg.hidden))
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr_actor, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr_critic, fused=True)
        self.ou_state = np.zeros(num_envs)

    # ---------------------------------------------------------------- action units
    def to_unit(self, power_w: np.ndarray) -> np.ndarray:
        return self.amap.to_unit(power_w)

    def to_w(self, u: np.ndarray) -> np.ndarray:
        return self.amap.to_w(u)

    def expert_request_w(self, expert_w: np.ndarray) -> np.ndarray:
        """The expert's engine power as a request: engine off (0 W) is the off band's middle."""
        return np.where(np.asarray(expert_w) <= 0.0, self.off_request_w, expert_w)

    def stored_unit(self, request_w: np.ndarray, applied_w: np.ndarray) -> np.ndarray:
        """The applied action in unit form. A request the model applied as asked (a request <= 0 is
        'engine off' as asked) is stored as requested, so the off band keeps its spread."""
        as_asked = np.abs(applied_w - np.clip(request_w, 0.0, self.high_w)) <= 1e-6
        return self.to_unit(np.where(as_asked, request_w, applied_w))

    def also_requested(self, request_w: np.ndarray, applied_w: np.ndarray) -> np.ndarray:
        """Where the projection moved a request: that request is stored too, with the same outcome,
        so the critic learns what asking for an infeasible power leads to (without it the critic
        extrapolates there and the actor is drawn to requests that are never executed)."""
        return np.abs(applied_w - np.clip(request_w, 0.0, self.high_w)) > 1e-6

    # ---------------------------------------------------------------- acting
    def epsilon(self, progress: np.ndarray) -> np.ndarray:
        c = self.cfg
        if not self.guided or c.expert_eps0 <= 0.0:
            return np.zeros_like(progress)
        return c.expert_eps0 * (c.expert_eps_base ** progress if c.expert_eps_decay else np.ones_like(progress))

    def act(self, obs: np.ndarray, expert_w: np.ndarray, progress: np.ndarray, rng: np.random.Generator,
            explore: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Requested engine power [B] in W, and which envs executed the expert's action."""
        c = self.cfg
        with torch.no_grad():
            u = self.actor(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(float)
        b = len(u)
        from_expert = np.zeros(b, bool)
        if not explore:
            return self.to_w(u), from_expert
        std = c.noise_std + (c.noise_std_final - c.noise_std) * np.clip(progress, 0.0, 1.0)
        z = rng.standard_normal(b)
        if c.noise == "ou":  # Ornstein-Uhlenbeck: x <- x - theta x + std z, per env
            x = self.ou_state[:b]
            x += -c.ou_theta * x + std * z
            noise = x.copy()
        else:
            noise = std * z
        u = np.clip(u + noise, -1.0, 1.0)
        if self.guided:
            coin = rng.random(b)
            z_e = rng.standard_normal(b)
            from_expert = np.isfinite(expert_w) & (coin < self.epsilon(progress))
            u_e = np.clip(self.to_unit(self.expert_request_w(np.nan_to_num(expert_w))) + c.expert_noise_std * z_e,
                          -1.0, 1.0)
            u = np.where(from_expert, u_e, u)
        request = self.to_w(u)
        if self.guided and c.expert_noise_std == 0.0:
            # executed exactly as the expert asked (no round trip through unit actions)
            request = np.where(from_expert, self.expert_request_w(np.nan_to_num(expert_w)), request)
        return request, from_expert

    def reset_noise(self) -> None:
        self.ou_state[:] = 0.0

    # ---------------------------------------------------------------- learning
    def update(self, buf: ReplayBuffer, rng: np.random.Generator, beta: float, progress: float) -> dict:
        c = self.cfg
        rows, batch, weights = buf.sample(c.batch_size, rng, beta)
        obs = torch.as_tensor(batch["obs"])
        u = torch.as_tensor(batch["action"])
        reward = torch.as_tensor(batch["reward"])
        next_obs = torch.as_tensor(batch["next_obs"])
        done = torch.as_tensor(batch["done"])
        w = torch.as_tensor(weights)

        with torch.no_grad():
            target = reward + c.gamma * (1.0 - done) * self.critic_target(next_obs, self.actor_target(next_obs))
        td = target - self.critic(obs, u)
        critic_loss = (w * td.pow(2)).mean()
        self.critic_opt.zero_grad()
        critic_loss.backward()
        if c.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.critic.parameters(), c.grad_clip)
        self.critic_opt.step()

        pre = self.actor.net(obs).squeeze(-1)
        pi = torch.tanh(pre)
        actor_loss = -self.critic(obs, pi).mean()
        # saturation guard: beyond |pre| = 2.5 (u = +-0.987) tanh has no gradient left and the actor
        # would stay stuck at a bound (e.g. never starting the engine); zero inside that range
        actor_loss = actor_loss + (pre.abs() - 2.5).clamp(min=0.0).pow(2).mean()
        bc_loss = torch.zeros(())
        bc_w = self.bc_weight(progress)
        if bc_w > 0.0:
            expert = torch.as_tensor(batch["expert"])
            has = torch.isfinite(expert)
            u_e = torch.nan_to_num(expert)
            if c.bc_q_filter:
                with torch.no_grad():
                    has &= self.critic(obs, u_e) >= self.critic(obs, pi)
            n = has.sum().clamp(min=1)
            bc_loss = ((pi - u_e).pow(2) * has).sum() / n
            actor_loss = actor_loss + bc_w * bc_loss
        self.actor_opt.zero_grad()
        actor_loss.backward()
        if c.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.actor.parameters(), c.grad_clip)
        self.actor_opt.step()

        with torch.no_grad():  # soft target updates
            for p, tp in zip(self.actor.parameters(), self.actor_target.parameters(), strict=True):
                tp.lerp_(p, c.tau)
            for p, tp in zip(self.critic.parameters(), self.critic_target.parameters(), strict=True):
                tp.lerp_(p, c.tau)

        buf.update_priorities(rows, td.detach().numpy())
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss.item(), "bc_loss": bc_loss.item()}

    def bc_weight(self, progress: float) -> float:
        c = self.cfg
        if not self.guided or c.bc_weight <= 0.0:
            return 0.0
        if c.bc_decay:
            return float(c.bc_weight * (c.expert_eps_base ** progress if c.expert_eps_decay else 1.0))
        return float(c.bc_weight)

    # ---------------------------------------------------------------- state
    def state_dict(self) -> dict:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "actor_target": self.actor_target.state_dict(), "critic_target": self.critic_target.state_dict(),
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "ou_state": self.ou_state.copy()}

    def load_state_dict(self, d: dict) -> None:
        self.actor.load_state_dict(d["actor"])
        self.critic.load_state_dict(d["critic"])
        self.actor_target.load_state_dict(d["actor_target"])
        self.critic_target.load_state_dict(d["critic_target"])
        self.actor_opt.load_state_dict(d["actor_opt"])
        self.critic_opt.load_state_dict(d["critic_opt"])
        self.ou_state[...] = d["ou_state"]

    def policy_network(self) -> nn.Module:
        return self.actor

    def policy_meta(self) -> dict:
        return {"kind": "actor", **self.amap.meta()}
