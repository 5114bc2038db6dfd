"""One actor-critic algorithm, `TD3`, whose settings give DDPG, TD3 and the seed's expert-guided
DDPG (Stable-Baselines3's way: DDPG is TD3 with one critic, no target policy smoothing and an
actor update after every critic update).

- DDPG (Lillicrap et al. 2016; `agent=ddpg`): the defaults: agent.twin_critics=false,
  agent.target_noise_std=0, agent.policy_delay=1.
- TD3 (Fujimoto et al. 2018): agent.twin_critics=true (the smaller of two critics' targets),
  agent.target_noise_std > 0 (noise on the target action), agent.policy_delay=2.
- expert-guided ("modified") DDPG (`agent=ddpg_expert`, `agents.guidance`): any of the above plus
  the expert's actions in acting, replay and the actor loss.

The actor maps the normalised observation to u in [-1, 1] (tanh, `networks.squash`); `ActionMap`
turns u into the env's action (the equivalence action, or the requested engine power with an
engine-off band [action_low_w, 0] and the engine-on range [p_on_min_w, action_high_w]). The
critic Q(s, u) takes the same unit action. The agent owns its replay (uniform or prioritised,
optionally n-step); the deployed policy is the actor alone.
"""

from __future__ import annotations

import copy

import numpy as np
import torch
import torch.nn as nn
from torch.nn import functional

from hevems_cli.agents.action_map import ActionMap
from hevems_cli.agents.base import Transition, is_guided, linear_epsilon
from hevems_cli.agents.eager_adam import EagerAdam
from hevems_cli.agents.guidance import ExpertGuidance
from hevems_cli.agents.networks import (
    Actor,
    Critic,
    clip_grad_norm,
    parameter_list,
    saturation_penalty,
    soft_update,
    squash,
)
from hevems_cli.agents.nstep import NStepWindow, bootstrap_discount, episode_rows
from hevems_cli.agents.replay import ReplayBuffer, ReplaySamples
from hevems_cli.configs.train import CriticLoss, DDPGConfig, NoiseKind


def td_loss(td: torch.Tensor, w: torch.Tensor, kind: CriticLoss = CriticLoss.mse) -> torch.Tensor:
    """The critic's loss of its TD errors, importance-weighted: squared error (`mse`) or the Huber
    loss with delta 1 (`huber`, as Stable-Baselines3's DQN)."""
    if kind == CriticLoss.huber:
        return (w * functional.huber_loss(td, torch.zeros_like(td), reduction="none", delta=1.0)).mean()
    return (w * td.pow(2)).mean()


def _requires_grad(params: list[torch.Tensor], flag: bool) -> None:
    for p in params:
        p.requires_grad_(flag)


class TD3:
    """Networks, targets, optimisers, replay and noise state of one DDPG / TD3 / ddpg_expert agent."""

    def __init__(self, cfg: DDPGConfig, obs_dim: int, pe_max_w: float, num_envs: int, equivalence: bool = False):
        self.cfg = cfg
        # equivalence: the env's action is the equivalence action a in [-1, 1] (hevems_cli.env.factor_action),
        # always executed as asked (the action map is then the identity, no off band)
        self.equivalence = bool(equivalence)
        self.amap = a = ActionMap.for_agent(cfg, pe_max_w, equivalence)
        self.actor = Actor(obs_dim, list(cfg.hidden), a.low, a.high, a.p_on, a.low_share)
        self.critic = Critic(obs_dim, list(cfg.hidden))
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        # TD3's second critic (agent.twin_critics): the target is the smaller of the two
        self.critic2 = Critic(obs_dim, list(cfg.hidden)) if cfg.twin_critics else None
        self.critic2_target = copy.deepcopy(self.critic2) if cfg.twin_critics else None
        # parameter lists taken once, as the optimisers take theirs: the nets are only loaded in place
        self.actor_params, self.critic_params = parameter_list(self.actor), parameter_list(self.critic)
        self.critic2_params = parameter_list(self.critic2)
        self.soft_targets = [(self.actor_params, parameter_list(self.actor_target)),
                             (self.critic_params, parameter_list(self.critic_target))]
        if cfg.twin_critics:
            self.soft_targets.append((self.critic2_params, parameter_list(self.critic2_target)))
        self.actor_opt = EagerAdam(self.actor_params, lr=cfg.lr_actor, fused=True)
        self.critic_opt = EagerAdam(self.critic_params + self.critic2_params, lr=cfg.lr_critic, fused=True)
        self.guide = ExpertGuidance(cfg, a) if is_guided(cfg) else None
        self.n_updates = 0
        self._last_actor_loss = 0.0
        self.ou_state = np.zeros(num_envs)
        self.obs_dim = obs_dim
        self.replay = self.new_replay(permanent=0)
        self.window = NStepWindow(cfg.n_step, cfg.gamma, num_envs) if cfg.n_step > 1 else None

    def new_replay(self, permanent: int) -> ReplayBuffer:
        c = self.cfg
        return ReplayBuffer(self.obs_dim, c.memory_size, permanent, c.prioritized, c.per_alpha, c.per_eps)

    # ---------------------------------------------------------------- acting
    def act(self, obs: np.ndarray, progress: np.ndarray, rng: np.random.Generator | None,
            expert_action: np.ndarray | None = None, explore: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """The env's action [B] and which envs executed the expert's action."""
        u = self.greedy_unit(obs)
        if not explore:
            return self.amap.to_action(u), np.zeros(len(u), bool)
        u = self.noisy(u, progress, rng)
        if self.guide is None:
            return self.amap.to_action(u), np.zeros(len(u), bool)
        return self.guide.mix(u, expert_action, progress, rng)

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
    def stored_unit(self, action: np.ndarray, applied_action: np.ndarray) -> np.ndarray:
        """The applied action in unit form. A request the model applied as asked (a request <= 0 is
        'engine off' as asked) is stored as requested, so the off band keeps its spread."""
        if self.equivalence:
            return self.amap.to_unit(action)
        as_asked = np.abs(applied_action - np.clip(action, 0.0, self.amap.high)) <= 1e-6
        return self.amap.to_unit(np.where(as_asked, action, applied_action))

    def also_requested(self, action: np.ndarray, applied_action: np.ndarray) -> np.ndarray:
        """Where the projection moved a request: that request is stored too, with the same outcome,
        so the critic learns what asking for an infeasible power leads to (without it the critic
        extrapolates there and the actor is drawn to requests that are never executed)."""
        if self.equivalence:
            return np.zeros(len(action), bool)
        return np.abs(applied_action - np.clip(action, 0.0, self.amap.high)) > 1e-6

    def store(self, t: Transition) -> None:
        m = t.active
        action, applied = t.action[m], t.applied_action[m]
        target = None if self.guide is None else self.guide.bc_target(t.expert_action[m])
        unit, moved = self.stored_unit(action, applied), self.also_requested(action, applied)
        if self.window is not None:  # n-step rows: the request travels with its step until the row completes
            cols = {"obs": t.obs[m], "action": unit,
                    "requested": np.where(moved, self.amap.to_unit(action), np.nan),
                    "expert": np.full(len(unit), np.nan) if target is None else target}
            rows = self.window.push(np.flatnonzero(m), cols, t.reward[m], t.next_obs[m], t.done[m])
            if rows is not None:
                self._add_rows(rows)
            return
        self.replay.add(t.obs[m], unit, t.reward[m], t.next_obs[m], t.done[m], target)
        if moved.any():
            self.replay.add(t.obs[m][moved], self.amap.to_unit(action[moved]), t.reward[m][moved],
                            t.next_obs[m][moved], t.done[m][moved], None if target is None else target[moved])

    def _add_rows(self, rows: dict) -> None:
        """Completed n-step rows into the replay, and a second row with the request where the
        projection moved it (as `also_requested` does for one-step rows)."""
        self.replay.add(rows["obs"], rows["action"], rows["reward"], rows["next_obs"], rows["done"], rows["expert"],
                        rows["steps"])
        moved = np.isfinite(rows["requested"])
        if moved.any():
            self.replay.add(rows["obs"][moved], rows["requested"][moved], rows["reward"][moved],
                            rows["next_obs"][moved], rows["done"][moved], rows["expert"][moved], rows["steps"][moved])

    def preload(self, episodes: list[dict]) -> None:
        """Guidance piece 3: expert episodes (`env.play_open_loop` records of the expert's actions,
        training signal in `reward`) become the replay's permanent rows; call before the first `store`."""
        self.replay = self.new_replay(permanent=sum(len(ep["action"]) for ep in episodes))
        for ep in episodes:
            unit, expert = self.stored_unit(ep["action"], ep["applied_action"]), self.amap.to_unit(ep["action"])
            if self.window is None:
                self.replay.preload(ep["obs"], unit, ep["reward"], ep["next_obs"], ep["done"], expert)
            else:  # the expert's own n-step returns (its rows are the same states, one per step)
                r = episode_rows(self.cfg.n_step, self.cfg.gamma, {"obs": ep["obs"], "action": unit, "expert": expert},
                                 ep["reward"], ep["next_obs"], ep["done"])
                self.replay.preload(r["obs"], r["action"], r["reward"], r["next_obs"], r["done"], r["expert"], r["steps"])

    def ready(self) -> bool:
        return self.replay.ready(self.cfg)

    # ---------------------------------------------------------------- learning
    def update(self, rng: np.random.Generator, progress: float) -> dict:
        """One critic step; every `policy_delay`-th update also an actor step and the soft target updates."""
        c = self.cfg
        batch = self.replay.sample_annealed(c, rng, progress)
        obs = torch.as_tensor(batch.obs)
        td = self._critic_step(obs, batch)
        self.n_updates += 1
        bc_loss = 0.0
        if self.n_updates % c.policy_delay == 0:  # TD3's delayed actor (DDPG: every update)
            bc_loss = self._actor_step(obs, batch, progress)
            for params, target in self.soft_targets:
                soft_update(params, target, c.tau)
        self.replay.update_priorities(batch.rows, td.detach().numpy())
        return {"critic_loss": self._last_critic_loss, "actor_loss": self._last_actor_loss, "bc_loss": bc_loss}

    def _critic_step(self, obs: torch.Tensor, batch: ReplaySamples) -> torch.Tensor:
        """One critic step on the TD target; returns the TD errors (for the priorities)."""
        c = self.cfg
        u, w = torch.as_tensor(batch.action), torch.as_tensor(batch.weights)
        next_obs = torch.as_tensor(batch.next_obs)
        with torch.no_grad():
            next_u = self.actor_target(next_obs)
            if c.target_noise_std > 0:  # TD3's target policy smoothing
                eps = (torch.randn_like(next_u) * c.target_noise_std).clamp(-c.target_noise_clip, c.target_noise_clip)
                next_u = (next_u + eps).clamp(-1.0, 1.0)
            next_q = self.critic_target(next_obs, next_u)
            if self.critic2 is not None:
                next_q = torch.minimum(next_q, self.critic2_target(next_obs, next_u))
            target = torch.as_tensor(batch.reward) + bootstrap_discount(c, batch) * next_q
        td = target - self.critic(obs, u)
        critic_loss = td_loss(td, w, c.critic_loss)
        if self.critic2 is not None:
            critic_loss = critic_loss + td_loss(target - self.critic2(obs, u), w, c.critic_loss)
        self.critic_opt.zero_grad()
        critic_loss.backward()
        if c.grad_clip > 0:
            clip_grad_norm(self.critic_params, c.grad_clip)
            if self.critic2 is not None:
                clip_grad_norm(self.critic2_params, c.grad_clip)
        self.critic_opt.step()
        self._last_critic_loss = critic_loss.item()
        return td

    def _actor_step(self, obs: torch.Tensor, batch: ReplaySamples, progress: float) -> float:
        """One actor step; returns the behaviour-cloning loss for the curve (0 without guidance).

        The critic is frozen meanwhile (as Spinning Up's DDPG): its weights' gradients would be
        computed and thrown away (the critic step sets them to None first); the actor's, through the
        critic's input, are the same operations either way."""
        _requires_grad(self.critic_params, False)
        try:
            return self._actor_update(obs, batch, progress)
        finally:
            _requires_grad(self.critic_params, True)

    def _actor_update(self, obs: torch.Tensor, batch: ReplaySamples, progress: float) -> float:
        pre = self.actor.net(obs).squeeze(-1)
        pi = squash(pre)
        # saturation guard: beyond |pre| = SATURATION the action is at its bound with no gradient left
        actor_loss = self._policy_loss(obs, pi) + saturation_penalty(pre)
        bc_loss = 0.0
        if self.guide is not None:
            extra, bc_loss = self.guide.bc_term(obs, pi, batch, progress, self.critic)
            if extra is not None:
                actor_loss = actor_loss + extra
        self.actor_opt.zero_grad()
        actor_loss.backward()
        if self.cfg.grad_clip > 0:
            clip_grad_norm(self.actor_params, self.cfg.grad_clip)
        self.actor_opt.step()
        self._last_actor_loss = actor_loss.item()
        return bc_loss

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
