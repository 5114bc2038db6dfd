"""The actor's unit action u in [-1, 1] <-> the env's action (`ActionMap`).

Under `env.action=power` the env's action is the requested engine power (W); under
`env.action=equivalence` it is the equivalence action a in [-1, 1] (`hevems_cli.env.factor_action`)
and the map is the identity (bounds -1, 1, no off band). The bounds' names here are unit-free;
the policy format (`meta()`, the actor's buffers) keeps its `_w` keys.
"""

from __future__ import annotations

import numpy as np


class ActionMap:
    """Unit action u in [-1, 1] <-> the env's action (W under power actions), piecewise linear:

    u in [-1, u_on]     ->  [low, 0]          engine off (requests <= 0; a band when low < 0)
    u in (u_on, u_low]  ->  (0, p_on]         low powers: a sliver, low_share of the on range
    u in (u_low, 1]     ->  (p_on, high]      engine on

    u_on splits the unit range in proportion to the off span and high - p_on. With
    low_share = 0 (the default) u_low = u_on: powers in (0, p_on) cannot be requested (a
    gap): at such loads the engine's BSFC is poor and DP never uses them, and without the gap the
    critic's valley between "off" and the efficient powers traps a deterministic actor. With
    low_share > 0 they can, on a narrow stretch of u: the action set stays [0, high]
    while the actor's smooth output rarely lands there.
    """

    def __init__(self, low: float, high: float, p_on: float = 0.0, low_share: float = 0.0,
                 equivalence: bool = False):
        if not low <= 0.0 <= p_on < high:
            raise ValueError(f"agent.action_low_w <= 0 <= agent.p_on_min_w < action_high_w needed, got "
                             f"{low}, {p_on}, {high}")
        if not 0.0 <= low_share < 1.0 or (low_share > 0.0 and p_on <= 0.0):
            raise ValueError(f"agent.low_power_share must lie in [0, 1) and needs agent.p_on_min_w > 0, got "
                             f"{low_share} with p_on_min_w {p_on}")
        self.low, self.high, self.p_on = float(low), float(high), float(p_on)
        self.low_share = float(low_share)
        # the env's action is the equivalence action (the bounds are then -1, 1, 0: the identity)
        self.equivalence = bool(equivalence)
        off_span, on_span = -self.low, self.high - self.p_on
        self.u_on = -1.0 + 2.0 * off_span / (off_span + on_span)
        self.u_low = self.u_on + self.low_share * (1.0 - self.u_on)
        # the request that stands for "engine off": the middle of the off band (0 without one)
        self.off_action = self.low / 2.0

    @classmethod
    def for_agent(cls, cfg, pe_max_w: float, equivalence: bool) -> ActionMap:
        """An actor-based agent's map: its config's bounds (W; action_high_w None: the engine's
        P_max), or for equivalence actions the identity on [-1, 1]."""
        if equivalence:
            return cls(-1.0, 1.0, 0.0, 0.0, equivalence=True)
        high_w = float(cfg.action_high_w if cfg.action_high_w is not None else pe_max_w)
        if high_w > pe_max_w + 1e-6:
            raise ValueError(f"agent.action_high_w: {high_w} exceeds the engine's P_max ({pe_max_w:.0f} W)")
        return cls(float(cfg.action_low_w), high_w, float(cfg.p_on_min_w), float(getattr(cfg, "low_power_share", 0.0)))

    def to_action(self, u):
        """The env's action of the unit action u."""
        u = np.clip(np.asarray(u, float), -1.0, 1.0)
        off = self.low + (u + 1.0) / max(self.u_on + 1.0, 1e-12) * (0.0 - self.low)
        on = self.p_on + (u - self.u_low) / (1.0 - self.u_low) * (self.high - self.p_on)
        if self.low_share > 0.0:
            low = (u - self.u_on) / (self.u_low - self.u_on) * self.p_on
            on = np.where(u <= self.u_low, low, on)
        return np.where(u <= self.u_on, off, on)

    def to_unit(self, action):
        """The unit action of the env's action (inverse of `to_action` outside the gap)."""
        a = np.asarray(action, float)
        off = -1.0 + (np.clip(a, self.low, 0.0) - self.low) / (-self.low) * (self.u_on + 1.0) \
            if self.low < 0 else np.full(a.shape, -1.0)
        on = self.u_low + (np.clip(a, self.p_on, self.high) - self.p_on) / (self.high - self.p_on) \
            * (1.0 - self.u_low)
        if self.low_share > 0.0:
            low = self.u_on + np.clip(a, 0.0, self.p_on) / self.p_on * (self.u_low - self.u_on)
            on = np.where(a <= self.p_on, low, on)
        return np.where(a <= 0.0, off, on)

    def expert_action(self, expert: np.ndarray) -> np.ndarray:
        """The expert's action as this agent asks for it: an engine power <= 0 W ("off") is the off
        band's middle (equivalence actions: the expert's action as it is)."""
        if self.equivalence:
            return np.asarray(expert, float)
        return np.where(np.asarray(expert) <= 0.0, self.off_action, expert)

    def meta(self) -> dict:
        """The bounds in the policy format (`policy.json` keys)."""
        return {"action_low_w": self.low, "action_high_w": self.high, "p_on_min_w": self.p_on,
                "low_power_share": self.low_share}
