"""DDPG (Lillicrap et al. 2016); the seed's expert-guided variant is `agents.ddpg_expert`.

The actor maps the normalised observation to u in [-1, 1] (tanh); `ActionMap` turns u into the
requested engine power (its bounds are registered buffers of the actor): an engine-off band
[action_low_w, 0] and the engine-on range [p_on_min_w, action_high_w]. The critic Q(s, u) takes
the same unit action.

The agent owns its replay (`ReplayBuffer`, uniform or prioritised); the deployed policy is the
actor alone. `DDPGExpert` (agents/ddpg_expert.py) overrides the hooks `act`, `bc_target` and
`_actor_loss_extra`.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn as nn

from hevems_cli.agents.base import Transition, linear_epsilon
from hevems_cli.agents.nstep import NStepWindow, bootstrap_discount
from hevems_cli.agents.replay import ReplayBuffer
from hevems_cli.configs.train import DDPGConfig, NoiseKind

# the actor's pre-activation beyond which its loss pushes back (tanh has no gradient left there);
# the unit action reaches its bounds at this point, so both bounds (e.g. engine off at u = -1
# with the seed's action [0, P_max]) remain reachable
SATURATION = 2.5
TANH_AT_SATURATION = float(np.tanh(SATURATION))


def squash(pre: torch.Tensor, tanh_at_saturation: float = TANH_AT_SATURATION) -> torch.Tensor:
    """The unit action of the actor's pre-activation: tanh rescaled to reach +-1 at |pre| = SATURATION
    (the constant is an argument: TorchScript, used by `hev export`, cannot read module globals)."""
    return (torch.tanh(pre) / tanh_at_saturation).clamp(-1.0, 1.0)


def mlp(n_in: int, hidden: list[int], n_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(n_in, h), nn.ReLU()]
        n_in = h
    layers.append(nn.Linear(n_in, n_out))
    return nn.Sequential(*layers)


class ActionMap:
    """Unit action u in [-1, 1] <-> requested engine power (W), piecewise linear:

    u in [-1, u_on]     ->  [action_low_w, 0]            engine off (requests <= 0; a band when low < 0)
    u in (u_on, u_low]  ->  (0, p_on_min_w]              low powers: a sliver, low_share of the on range
    u in (u_low, 1]     ->  (p_on_min_w, action_high_w]  engine on

    u_on splits the unit range in proportion to the off span and action_high_w - p_on_min_w. With
    low_share = 0 (the default) u_low = u_on: powers in (0, p_on_min_w) cannot be requested (a
    gap): at such loads the engine's BSFC is poor and DP never uses them, and without the gap the
    critic's valley between "off" and the efficient powers traps a deterministic actor. With
    low_share > 0 they can, on a narrow stretch of u: the action set stays [0, action_high_w]
    while the actor's smooth output rarely lands there.
    """

    def __init__(self, low_w: float, high_w: float, p_on_min_w: float = 0.0, low_share: float = 0.0):
        if not low_w <= 0.0 <= p_on_min_w < high_w:
            raise ValueError(f"agent.action_low_w <= 0 <= agent.p_on_min_w < action_high_w needed, got "
                             f"{low_w}, {p_on_min_w}, {high_w}")
        if not 0.0 <= low_share < 1.0 or (low_share > 0.0 and p_on_min_w <= 0.0):
            raise ValueError(f"agent.low_power_share must lie in [0, 1) and needs agent.p_on_min_w > 0, got "
                             f"{low_share} with p_on_min_w {p_on_min_w}")
        self.low_w, self.high_w, self.p_on_w = float(low_w), float(high_w), float(p_on_min_w)
        self.low_share = float(low_share)
        off_span, on_span = -self.low_w, self.high_w - self.p_on_w
        self.u_on = -1.0 + 2.0 * off_span / (off_span + on_span)
        self.u_low = self.u_on + self.low_share * (1.0 - self.u_on)
        # the request that stands for "engine off": the middle of the off band (0 without one)
        self.off_request_w = self.low_w / 2.0

    def to_w(self, u):
        u = np.clip(np.asarray(u, float), -1.0, 1.0)
        off = self.low_w + (u + 1.0) / max(self.u_on + 1.0, 1e-12) * (0.0 - self.low_w)
        on = self.p_on_w + (u - self.u_low) / (1.0 - self.u_low) * (self.high_w - self.p_on_w)
        if self.low_share > 0.0:
            low = (u - self.u_on) / (self.u_low - self.u_on) * self.p_on_w
            on = np.where(u <= self.u_low, low, on)
        return np.where(u <= self.u_on, off, on)

    def to_unit(self, w):
        w = np.asarray(w, float)
        off = -1.0 + (np.clip(w, self.low_w, 0.0) - self.low_w) / (-self.low_w) * (self.u_on + 1.0) \
            if self.low_w < 0 else np.full(w.shape, -1.0)
        on = self.u_low + (np.clip(w, self.p_on_w, self.high_w) - self.p_on_w) / (self.high_w - self.p_on_w) \
            * (1.0 - self.u_low)
        if self.low_share > 0.0:
            low = self.u_on + np.clip(w, 0.0, self.p_on_w) / self.p_on_w * (self.u_low - self.u_on)
            on = np.where(w <= self.p_on_w, low, on)
        return np.where(w <= 0.0, off, on)

    def meta(self) -> dict:
        return {"action_low_w": self.low_w, "action_high_w": self.high_w, "p_on_min_w": self.p_on_w,
                "low_power_share": self.low_share}


class Actor(nn.Module):
    def __init__(self, obs_dim: int, hidden: list[int], action_low_w: float, action_high_w: float,
                 p_on_min_w: float = 0.0, low_power_share: float = 0.0):
        super().__init__()
        self.net = mlp(obs_dim, hidden, 1)
        self.tanh_at_saturation = TANH_AT_SATURATION
        amap = ActionMap(action_low_w, action_high_w, p_on_min_w, low_power_share)
        self.register_buffer("action_low_w", torch.tensor(amap.low_w))
        self.register_buffer("action_high_w", torch.tensor(amap.high_w))
        self.register_buffer("p_on_min_w", torch.tensor(amap.p_on_w))
        self.register_buffer("u_on", torch.tensor(amap.u_on))
        # not in the state dict: it comes from the policy's meta, so actors saved before it load
        self.register_buffer("u_low", torch.tensor(amap.u_low), persistent=False)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Unit action u in [-1, 1], shape [B]."""
        return squash(self.net(obs), self.tanh_at_saturation).squeeze(-1)

    def engine_power_w(self, obs: torch.Tensor) -> torch.Tensor:
        """The requested engine power (ActionMap in torch, for export)."""
        u = self(obs)
        off = self.action_low_w + (u + 1.0) / (self.u_on + 1.0).clamp(min=1e-12) * (-self.action_low_w)
        on = self.p_on_min_w + (u - self.u_low) / (1.0 - self.u_low) * (self.action_high_w - self.p_on_min_w)
        low = (u - self.u_on) / (self.u_low - self.u_on).clamp(min=1e-12) * self.p_on_min_w
        on = torch.where(u <= self.u_low, low, on)
        return torch.where(u <= self.u_on, off, on)


class Critic(nn.Module):
    def __init__(self, obs_dim: int, hidden: list[int]):
        super().__init__()
        self.net = mlp(obs_dim + 1, hidden, 1)

    def forward(self, obs: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, u.unsqueeze(-1)], dim=-1)).squeeze(-1)


class DDPG:
    """Networks, targets, optimisers, replay and noise state of one DDPG agent."""

    def __init__(self, cfg: DDPGConfig, obs_dim: int, pe_max_w: float, num_envs: int, equivalence: bool = False):
        self.cfg = cfg
        # equivalence: the env's action is the equivalence action a in [-1, 1] (hevems_cli.env.equivalence),
        # always executed as asked; the "_w" requests below then hold a (the identity map, no off band)
        self.equivalence = bool(equivalence)
        if self.equivalence:
            self.low_w, self.high_w, p_on_w, low_share = -1.0, 1.0, 0.0, 0.0
        else:
            self.low_w = float(cfg.action_low_w)
            self.high_w = float(cfg.action_high_w if cfg.action_high_w is not None else pe_max_w)
            p_on_w = float(cfg.p_on_min_w)
            low_share = float(cfg.low_power_share)
            if self.high_w > pe_max_w + 1e-6:
                raise ValueError(f"agent.action_high_w: {self.high_w} exceeds the engine's P_max ({pe_max_w:.0f} W)")
        self.amap = ActionMap(self.low_w, self.high_w, p_on_w, low_share)
        self.off_request_w = self.amap.off_request_w
        self.actor = Actor(obs_dim, list(cfg.hidden), self.low_w, self.high_w, p_on_w, low_share)
        self.critic = Critic(obs_dim, list(cfg.hidden))
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        # TD3's second critic (agent.twin_critics): the target is the smaller of the two
        self.critic2 = Critic(obs_dim, list(cfg.hidden)) if cfg.twin_critics else None
        self.critic2_target = copy.deepcopy(self.critic2) if cfg.twin_critics else None
        critics = [*self.critic.parameters(), *(self.critic2.parameters() if cfg.twin_critics else [])]
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr_actor, fused=True)
        self.critic_opt = torch.optim.Adam(critics, lr=cfg.lr_critic, fused=True)
        self.n_updates = 0
        self._last_actor_loss = 0.0
        self.ou_state = np.zeros(num_envs)
        self.obs_dim = obs_dim
        self.replay = self.new_replay(permanent=0)
        self.window = NStepWindow(cfg.n_step, cfg.gamma, num_envs) if cfg.n_step > 1 else None

    def new_replay(self, permanent: int) -> ReplayBuffer:
        c = self.cfg
        return ReplayBuffer(self.obs_dim, c.memory_size, permanent, c.prioritized, c.per_alpha, c.per_eps)

    # ---------------------------------------------------------------- action units
    def to_unit(self, power_w: np.ndarray) -> np.ndarray:
        return self.amap.to_unit(power_w)

    def to_w(self, u: np.ndarray) -> np.ndarray:
        return self.amap.to_w(u)

    def stored_unit(self, request_w: np.ndarray, applied_w: np.ndarray) -> np.ndarray:
        """The applied action in unit form. A request the model applied as asked (a request <= 0 is
        'engine off' as asked) is stored as requested, so the off band keeps its spread."""
        if self.equivalence:
            return self.to_unit(request_w)
        as_asked = np.abs(applied_w - np.clip(request_w, 0.0, self.high_w)) <= 1e-6
        return self.to_unit(np.where(as_asked, request_w, applied_w))

    def also_requested(self, request_w: np.ndarray, applied_w: np.ndarray) -> np.ndarray:
        """Where the projection moved a request: that request is stored too, with the same outcome,
        so the critic learns what asking for an infeasible power leads to (without it the critic
        extrapolates there and the actor is drawn to requests that are never executed)."""
        if self.equivalence:
            return np.zeros(len(request_w), bool)
        return np.abs(applied_w - np.clip(request_w, 0.0, self.high_w)) > 1e-6

    # ---------------------------------------------------------------- acting
    def act(self, obs: np.ndarray, progress: np.ndarray, rng: np.random.Generator | None,
            expert_w: np.ndarray | None = None, explore: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Requested engine power [B] in W, and which envs executed the expert's action (none)."""
        u = self.greedy_unit(obs)
        if explore:
            u = self.noisy(u, progress, rng)
        return self.to_w(u), np.zeros(len(u), bool)

    def greedy_unit(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.actor(torch.as_tensor(obs, dtype=torch.float32)).numpy().astype(float)

    def noisy(self, u: np.ndarray, progress: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """u plus exploration noise (std falling linearly over training), clipped to [-1, 1]."""
        c = self.cfg
        b = len(u)
        std = c.noise_std + (c.noise_std_final - c.noise_std) * np.clip(progress, 0.0, 1.0)
        z = rng.standard_normal(b)
        if c.noise == NoiseKind.ou:  # Ornstein-Uhlenbeck: x <- x - theta x + std z, per env
            x = self.ou_state[:b]
            x += -c.ou_theta * x + std * z
            noise = x.copy()
        else:
            noise = std * z
        u = np.clip(u + noise, -1.0, 1.0)
        if c.uniform_eps_start > 0.0 or c.uniform_eps_end > 0.0:
            # the critic then sees every action in every region of the state, not only the actor's
            eps = linear_epsilon(progress, c.uniform_eps_start, c.uniform_eps_end, c.uniform_eps_decay_fraction)
            coin, uniform = rng.random(b), rng.uniform(-1.0, 1.0, b)
            u = np.where(coin < eps, uniform, u)
        return u

    def reset_noise(self) -> None:
        self.ou_state[:] = 0.0

    # ---------------------------------------------------------------- replay
    def bc_target(self, expert_w: np.ndarray) -> np.ndarray | None:
        """The expert's action in unit form for the behaviour-cloning column (DDPG: none)."""
        return None

    def store(self, t: Transition) -> None:
        m = t.active
        request, applied = t.request_w[m], t.applied_w[m]
        target = self.bc_target(t.expert_w[m])
        unit, moved = self.stored_unit(request, applied), self.also_requested(request, applied)
        if self.window is not None:  # n-step rows: the request travels with its step until the row completes
            cols = {"obs": t.obs[m], "action": unit, "requested": np.where(moved, self.to_unit(request), np.nan),
                    "expert": np.full(len(unit), np.nan) if target is None else target}
            rows = self.window.push(np.flatnonzero(m), cols, t.reward[m], t.next_obs[m], t.done[m])
            if rows is not None:
                self._add_rows(rows)
            return
        self.replay.add(t.obs[m], unit, t.reward[m], t.next_obs[m], t.done[m], target)
        if moved.any():
            self.replay.add(t.obs[m][moved], self.to_unit(request[moved]), t.reward[m][moved], t.next_obs[m][moved],
                            t.done[m][moved], None if target is None else target[moved])

    def _add_rows(self, rows: dict) -> None:
        """Completed n-step rows into the replay, and a second row with the request where the
        projection moved it (as `also_requested` does for one-step rows)."""
        self.replay.add(rows["obs"], rows["action"], rows["reward"], rows["next_obs"], rows["done"], rows["expert"],
                        rows["steps"])
        moved = np.isfinite(rows["requested"])
        if moved.any():
            self.replay.add(rows["obs"][moved], rows["requested"][moved], rows["reward"][moved],
                            rows["next_obs"][moved], rows["done"][moved], rows["expert"][moved], rows["steps"][moved])

    def ready(self) -> bool:
        return len(self.replay) >= max(self.cfg.learning_starts, self.cfg.batch_size)

    # ---------------------------------------------------------------- learning
    def update(self, rng: np.random.Generator, progress: float) -> dict:
        c = self.cfg
        beta = c.per_beta0 + (1.0 - c.per_beta0) * min(1.0, progress)
        rows, batch, weights = self.replay.sample(c.batch_size, rng, beta)
        obs = torch.as_tensor(batch["obs"])
        td = self._critic_step(obs, batch, torch.as_tensor(weights))
        self.n_updates += 1
        if self.n_updates % c.policy_delay:  # TD3's delayed actor: critic only this update
            self.replay.update_priorities(rows, td.detach().numpy())
            return {"critic_loss": self._last_critic_loss, "actor_loss": self._last_actor_loss, "bc_loss": 0.0}
        pre = self.actor.net(obs).squeeze(-1)
        pi = squash(pre)
        actor_loss = self._policy_loss(obs, pi)
        # saturation guard: beyond |pre| = SATURATION the action is at its bound with no gradient
        # left and the actor would stay stuck there (e.g. never starting the engine); zero inside
        actor_loss = actor_loss + (pre.abs() - SATURATION).clamp(min=0.0).pow(2).mean()
        extra, bc_loss = self._actor_loss_extra(obs, pi, batch, progress)
        if extra is not None:
            actor_loss = actor_loss + extra
        self.actor_opt.zero_grad()
        actor_loss.backward()
        if c.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.actor.parameters(), c.grad_clip)
        self.actor_opt.step()
        with torch.no_grad():  # soft target updates
            for net, target in self._target_pairs():
                for p, tp in zip(net.parameters(), target.parameters(), strict=True):
                    tp.lerp_(p, c.tau)
        self.replay.update_priorities(rows, td.detach().numpy())
        self._last_actor_loss = actor_loss.item()
        return {"critic_loss": self._last_critic_loss, "actor_loss": self._last_actor_loss, "bc_loss": bc_loss}

    def _target_pairs(self) -> list[tuple[nn.Module, nn.Module]]:
        pairs = [(self.actor, self.actor_target), (self.critic, self.critic_target)]
        return pairs + ([(self.critic2, self.critic2_target)] if self.critic2 is not None else [])

    def _policy_loss(self, obs: torch.Tensor, pi: torch.Tensor) -> torch.Tensor:
        """-Q(s, pi(s)) (the policy gradient), and where the search finds a better action u* (the best
        of `action_search` unit actions evenly on [-1, 1], by the critic) |pi(s) - u*|^2 instead.

        The policy gradient only climbs Q locally, and in u Q is not concave: "engine off" (u = -1
        with the seed's [0, P_max]) and the efficient powers are two peaks with the poor low powers
        between them, so a deterministic actor settles on the slope of one peak (we saw the engine
        run in 93 % of the driving steps at 5.6 kW, where DP runs it in 38 % at 12.4 kW). The search
        moves the actor to the better peak; the gradient refines it there (between grid points)."""
        q_pi = self.critic(obs, pi)
        better = self._search(obs, q_pi)
        if better is None:
            return -q_pi.mean()
        mask, u_best = better
        pull = self.cfg.action_search_weight * (pi - u_best).pow(2)
        return torch.where(mask, pull, -q_pi).mean()

    def _search(self, obs: torch.Tensor, q_pi: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor] | None:
        """Where a grid action beats pi(s) by the critic: (mask, that action); None when off."""
        k = self.cfg.action_search
        if k <= 1:
            return None
        with torch.no_grad():
            grid = torch.linspace(-1.0, 1.0, k)
            b = obs.shape[0]
            q = self.critic(obs.repeat_interleave(k, dim=0), grid.repeat(b)).view(b, k)
            best_q, best = q.max(dim=1)
            return best_q > q_pi.detach(), grid[best]

    def _critic_step(self, obs: torch.Tensor, batch: dict, w: torch.Tensor) -> torch.Tensor:
        """One critic step on the TD target; returns the TD errors (for the priorities)."""
        c = self.cfg
        u = torch.as_tensor(batch["action"])
        next_obs = torch.as_tensor(batch["next_obs"])
        with torch.no_grad():
            next_u = self.actor_target(next_obs)
            if c.target_noise_std > 0:  # TD3's target policy smoothing
                eps = (torch.randn_like(next_u) * c.target_noise_std).clamp(-c.target_noise_clip, c.target_noise_clip)
                next_u = (next_u + eps).clamp(-1.0, 1.0)
            next_q = self.critic_target(next_obs, next_u)
            if self.critic2 is not None:
                next_q = torch.minimum(next_q, self.critic2_target(next_obs, next_u))
            target = torch.as_tensor(batch["reward"]) + bootstrap_discount(c, batch) * next_q
        td = target - self.critic(obs, u)
        critic_loss = self._td_loss(td, w)
        if self.critic2 is not None:
            critic_loss = critic_loss + self._td_loss(target - self.critic2(obs, u), w)
        self.critic_opt.zero_grad()
        critic_loss.backward()
        if c.grad_clip > 0:
            nn.utils.clip_grad_norm_(self.critic.parameters(), c.grad_clip)
            if self.critic2 is not None:
                nn.utils.clip_grad_norm_(self.critic2.parameters(), c.grad_clip)
        self.critic_opt.step()
        self._last_critic_loss = critic_loss.item()
        return td

    @staticmethod
    def _td_loss(td: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """The critic's loss of its TD errors (importance-weighted squared error)."""
        return (w * td.pow(2)).mean()

    def _actor_loss_extra(self, obs: torch.Tensor, pi: torch.Tensor, batch: dict,
                          progress: float) -> tuple[torch.Tensor | None, float]:
        """A term added to the actor loss and its value for the curve (DDPG: none, 0)."""
        return None, 0.0

    # ---------------------------------------------------------------- state
    def state(self) -> dict:
        return {"actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "actor_target": self.actor_target.state_dict(), "critic_target": self.critic_target.state_dict(),
                "actor_opt": self.actor_opt.state_dict(), "critic_opt": self.critic_opt.state_dict(),
                "ou_state": self.ou_state.copy(), "replay": self.replay.state_dict(), "n_updates": self.n_updates,
                **({"critic2": self.critic2.state_dict(), "critic2_target": self.critic2_target.state_dict()}
                   if self.critic2 is not None else {})}

    def load_state(self, d: dict) -> None:
        self.actor.load_state_dict(d["actor"])
        self.critic.load_state_dict(d["critic"])
        self.actor_target.load_state_dict(d["actor_target"])
        self.critic_target.load_state_dict(d["critic_target"])
        self.actor_opt.load_state_dict(d["actor_opt"])
        self.critic_opt.load_state_dict(d["critic_opt"])
        self.ou_state[...] = d["ou_state"]
        self.replay.load_state_dict(d["replay"])
        self.n_updates = int(d.get("n_updates", 0))
        if self.critic2 is not None:
            self.critic2.load_state_dict(d["critic2"])
            self.critic2_target.load_state_dict(d["critic2_target"])

    def export(self) -> tuple[nn.Module, dict]:
        return self.actor, {"kind": "actor", **self.amap.meta()}
