"""The networks of the agents (CleanRL's shape: small MLPs, action bounds as registered buffers)
and the one soft target update.

- `Actor` (DDPG, TD3, ddpg_expert, bc): the normalised observation -> unit action u in [-1, 1]
  (`squash`); its buffers hold the `ActionMap` bounds so an exported actor maps u to the env's
  action by itself (`env_action`).
- `Critic`: Q(s, u) of the same unit action.
- `QNetwork` (DQL): one value per discrete level of the env's action.

The state-dict key names (`net.*`, `action_low_w`, `action_high_w`, `p_on_min_w`, `u_on`,
`levels_w`) are the policy and checkpoint format (policies written before this module existed
load unchanged); under `env.action=equivalence` the `_w` buffers hold the bounds of the unit-free
equivalence action (-1, 1, 0), under `env.action=power` watts.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
import torch
import torch.nn as nn

from hevems_cli.agents.action_map import ActionMap

# the actor's pre-activation beyond which its loss pushes back (tanh has no gradient left there);
# the unit action reaches its bounds at this point, so both bounds (e.g. engine off at u = -1
# with the seed's action [0, P_max]) remain reachable
SATURATION = 2.5
TANH_AT_SATURATION = float(np.tanh(SATURATION))


def squash(pre: torch.Tensor, tanh_at_saturation: float = TANH_AT_SATURATION) -> torch.Tensor:
    """The unit action of the actor's pre-activation: tanh rescaled to reach +-1 at |pre| = SATURATION
    (the constant is an argument: TorchScript, used by `hev export`, cannot read module globals)."""
    return (torch.tanh(pre) / tanh_at_saturation).clamp(-1.0, 1.0)


def saturation_penalty(pre: torch.Tensor) -> torch.Tensor:
    """Zero inside |pre| <= SATURATION, quadratic beyond: the actor's guard against a tanh stuck at
    its bound with no gradient left (e.g. never starting the engine)."""
    return (pre.abs() - SATURATION).clamp(min=0.0).pow(2).mean()


def mlp(n_in: int, hidden: list[int], n_out: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(n_in, h), nn.ReLU()]
        n_in = h
    layers.append(nn.Linear(n_in, n_out))
    return nn.Sequential(*layers)


def soft_update(params: Sequence[torch.Tensor], target: Sequence[torch.Tensor], tau: float) -> None:
    """target <- target + tau (params - target), tensor by tensor (Polyak averaging), for the
    parameter lists of a net and of its target (`list(net.parameters())`).

    One foreach call: on the CPU it runs the same `lerp_` on each tensor as a loop would (so the
    same bits), without a Python step per tensor; raises if the two lists differ in length or
    shapes. The agents take the lists once, as their optimisers take theirs (the modules are only
    ever loaded in place): walking a 32x32 critic's module tree for them was two thirds of the call
    (48 -> 15 us measured)."""
    with torch.no_grad():
        torch._foreach_lerp_(target, params, tau)


def parameter_list(net: nn.Module | None) -> list[torch.Tensor]:
    """The net's parameters in `parameters()` order, as `soft_update` and `clip_grad_norm` take them
    (none for an absent net)."""
    return [] if net is None else list(net.parameters())


def clip_grad_norm(params: Iterable[torch.Tensor], max_norm: float) -> None:
    """`torch.nn.utils.clip_grad_norm_(params, max_norm)` for parameters on one device and dtype
    (ours: CPU float32): the same operations in the same order (the norm of each gradient, the norm
    of those, the coefficient min(max_norm / (norm + 1e-6), 1), one multiply), so the same bits
    (tests/unit/test_agents.py), without its grouping by device and dtype, which was 57 % of the
    call on these small networks (124 -> 53 us measured, two calls per update; 92 -> 63 us more
    with the agents' parameter lists taken once rather than a `parameters()` walk a call)."""
    with torch.no_grad():
        grads = [p.grad for p in params if p.grad is not None]
        if not grads:
            return
        total = torch.linalg.vector_norm(torch.stack(torch._foreach_norm(grads, 2.0)), 2.0)
        torch._foreach_mul_(grads, torch.clamp(max_norm / (total + 1e-6), max=1.0))


class Actor(nn.Module):
    def __init__(self, obs_dim: int, hidden: list[int], action_low: float, action_high: float,
                 p_on_min: float = 0.0, low_power_share: float = 0.0):
        super().__init__()
        self.net = mlp(obs_dim, hidden, 1)
        self.tanh_at_saturation = TANH_AT_SATURATION
        amap = ActionMap(action_low, action_high, p_on_min, low_power_share)
        # buffer names: the state-dict format (see the module docstring)
        self.register_buffer("action_low_w", torch.tensor(amap.low))
        self.register_buffer("action_high_w", torch.tensor(amap.high))
        self.register_buffer("p_on_min_w", torch.tensor(amap.p_on))
        self.register_buffer("u_on", torch.tensor(amap.u_on))
        # not in the state dict: it comes from the policy's meta, so actors saved before it load
        self.register_buffer("u_low", torch.tensor(amap.u_low), persistent=False)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Unit action u in [-1, 1], shape [B]."""
        return squash(self.net(obs), self.tanh_at_saturation).squeeze(-1)

    def env_action(self, obs: torch.Tensor) -> torch.Tensor:
        """The env's action of u (`ActionMap.to_action` in torch, for export): the requested engine
        power in W (power actions) or the equivalence action (the identity map)."""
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


class QNetwork(nn.Module):
    def __init__(self, obs_dim: int, hidden: list[int], levels: np.ndarray):
        super().__init__()
        self.net = mlp(obs_dim, hidden, len(levels))
        # the env's action of each output (W, or equivalence actions); the name is the state-dict format
        self.register_buffer("levels_w", torch.as_tensor(levels, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)

    def env_action(self, obs: torch.Tensor) -> torch.Tensor:
        return self.levels_w[self(obs).argmax(dim=-1)]
