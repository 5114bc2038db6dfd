"""The equivalence-factor action (`env.action=equivalence`): the agent sets the price of charge,
the model picks the engine power.

The agent's action a in [-1, 1] sets the equivalence factor (g of fuel per unit SoC)

    lambda(a) = lambda_0 (1 + span a),   lambda_0 = `model.equivalence_factor.engine_g_per_soc` (vehicle data),

and the engine power of the step is the grid power minimising fuel_g - lambda dSoC among those
feasible at the actual SoC (`model.equivalence_factor.ecms_engine_power`, the kernel of
`controller=ecms`). Why (docs/train.md, "The action"): with the default signal the step optimum
is the adaptive-ECMS argmin, a discontinuous function of the state (engine off against the
efficient powers); an actor network over engine power smooths it and loses 1-2 % of fuel to it
(measured: actor 97.2 %, the critic's own argmax 97.4 %, the signal's exact argmin 98.5 % of DP
on cycle2). Over lambda the best action is a smooth function of the state and the exact argmin
is the model's.

What an agent stores, is scored on and exports is the action a; the engine power is a function of
(a, state) computed by the same kernel in training (`EquivalenceActionEnv`), in a deployed
`Policy` and in `hev eval`. `implied_actions` turns an expert's engine powers (DP's) into actions:
per step the a whose argmin comes closest to the expert's power (the middle of the tied range).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hevems_cli.configs.train import ActionKind
from hevems_cli.model import powertrain
from hevems_cli.model.api import CycleSteps, evaluate_actions
from hevems_cli.model.equivalence_factor import ecms_engine_power, engine_g_per_soc
from hevems_cli.model.powertrain import SPLIT_FIELDS

ACTION_KIND = "equivalence"


@njit(cache=True)
def engine_power_of_action(pt, vbar, force, pd, dt, soc, a, lam0, span, grid_w, out):
    """The engine power (W, >= 0) that action `a` asks for at this step and SoC."""
    a = min(max(a, -1.0), 1.0)
    pe = ecms_engine_power(pt, vbar, force, pd, dt, soc, lam0 * (1.0 + span * a), grid_w, False, 0.0, 1.0, out)
    return max(pe, 0.0)  # nothing feasible: the env's projection decides, as for any request


@njit(cache=True)
def _engine_powers(pt, vbar, force, pd, dt, start, length, cyc, k, soc, active, action, lam0, span, grid_w,
                   engine_w):
    out = np.zeros(SPLIT_FIELDS)
    for b in range(cyc.shape[0]):
        if not active[b]:
            engine_w[b] = 0.0
            continue
        i = start[cyc[b]] + min(k[b], length[cyc[b]] - 1)
        engine_w[b] = engine_power_of_action(pt, vbar[i], force[i], pd[i], dt[i], soc[b], action[b], lam0, span,
                                             grid_w, out)


@njit(cache=True)
def _implied(pt, vbar, force, pd, dt, soc, target_w, levels, lam0, span, grid_w, actions):
    """`engine_power_of_action` at every level, with the model evaluated once per grid power and
    step instead of once per level (the levels only reprice the same outcomes): the same floating-
    point operations in the same order as `ecms_engine_power`, so the same argmin, ties included
    (tests/unit/test_equivalence_action.py compares the two)."""
    out = np.zeros(SPLIT_FIELDS)
    n = int(math.floor(pt.pe_max_w / grid_w + 1e-9)) + 1
    if n * grid_w < pt.pe_max_w + 0.5 * grid_w:
        n += 1  # as in ecms_engine_power: the engine maximum is always a candidate
    pe_grid, fuel, dsoc = np.empty(n), np.empty(n), np.empty(n)
    for i in range(vbar.shape[0]):
        if pd[i] <= 0.0:
            actions[i] = 0.0  # braking or standstill: every action gives engine off
            continue
        m = 0  # the feasible grid powers of this step, in increasing order
        for g in range(n):
            pe = min(g * grid_w, pt.pe_max_w)
            ok, nxt, f = powertrain.step_outcome(pt, vbar[i], force[i], pd[i], dt[i], pe, soc[i], out)
            if ok:
                pe_grid[m], fuel[m], dsoc[m] = pe, f, nxt - soc[i]
                m += 1
        best_d, first, last = np.inf, 0, 0
        for j in range(levels.shape[0]):
            a = min(max(levels[j], -1.0), 1.0)
            lam = lam0 * (1.0 + span * a)
            best, best_j = -1.0, np.inf
            for q in range(m):
                cost = fuel[q] - lam * dsoc[q]
                if cost < best_j:
                    best, best_j = pe_grid[q], cost
            d = abs(max(best, 0.0) - target_w[i])
            if d < best_d - 1e-6:
                best_d, first, last = d, j, j
            elif d <= best_d + 1e-6 and last == j - 1:
                last = j
        actions[i] = 0.5 * (levels[first] + levels[last])


class EquivalenceActionEnv:
    """A `VecEnv` (or wrapper of one) whose `step` takes equivalence actions a in [-1, 1].

    `step` returns the action as the applied action (it is always executed as asked; the engine
    power it led to is `engine_w`); everything else is the wrapped env's."""

    def __init__(self, env, lam0_g_per_soc: float, span: float, grid_w: float):
        self.env = env
        self.lam0, self.span, self.grid_w = float(lam0_g_per_soc), float(span), float(grid_w)
        self.engine_w = np.zeros(env.num_envs)

    def __getattr__(self, name):
        return getattr(self.env, name)

    def engine_powers_w(self, action: np.ndarray) -> np.ndarray:
        e, d = self.env, self.env.data
        a = np.ascontiguousarray(action, dtype=float)
        pe = np.zeros(e.num_envs)
        _engine_powers(e.pt, d.vbar, d.force, d.pd, d.dt, d.start, d.length, e.cyc, e.k, e.soc, e.active, a,
                       self.lam0, self.span, self.grid_w, pe)
        return pe

    def step(self, action: np.ndarray):
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        active = self.env.active.copy()
        obs, reward, done, applied_w, fuel_g = self.env.step(self.engine_powers_w(a))
        self.engine_w = applied_w
        return obs, reward, done, np.where(active, a, 0.0), fuel_g


def action_meta(env_cfg, pt) -> dict | None:
    """What a deployed policy needs to turn its action into an engine power (None: power actions)."""
    if env_cfg.action != ActionKind.equivalence:
        return None
    return {"kind": ACTION_KIND, "lambda0_g_per_soc": engine_g_per_soc(pt), "span": float(env_cfg.equivalence_span),
            "grid_step_w": float(env_cfg.equivalence_grid_w)}


def wrap_action(env, env_cfg, pt):
    """`env` taking the configured action (unchanged for power actions)."""
    meta = action_meta(env_cfg, pt)
    if meta is None:
        return env
    return EquivalenceActionEnv(env, meta["lambda0_g_per_soc"], meta["span"], meta["grid_step_w"])


def engine_power_w(pt, steps: CycleSteps, k: int, soc: float, a: float, meta: dict, out: np.ndarray) -> float:
    """The engine power of action `a` at step k of `steps` (a deployed policy's decision)."""
    return float(engine_power_of_action(pt, steps.vbar_mps[k], steps.force_n[k], steps.p_demand_w[k], steps.dt_s[k],
                                        float(soc), float(a), meta["lambda0_g_per_soc"], meta["span"],
                                        meta["grid_step_w"], out))


def implied_actions(pt, steps: CycleSteps, engine_w: np.ndarray, problem, meta: dict, levels: int = 81) -> np.ndarray:
    """Per step, the action whose engine power comes closest to the expert's `engine_w` at the SoC
    the expert's own sequence reaches (the expert's engine powers applied from SoC_0)."""
    traj = evaluate_actions(pt, steps, engine_w, problem.soc_initial, problem.soc_ref, problem.delta)
    soc = np.concatenate([[float(problem.soc_initial)], traj["soc_next"].to_numpy(float)[:-1]])
    actions = np.zeros(steps.n)
    _implied(pt, steps.vbar_mps, steps.force_n, steps.p_demand_w, steps.dt_s, soc,
             np.ascontiguousarray(engine_w, dtype=float), np.linspace(-1.0, 1.0, levels), meta["lambda0_g_per_soc"],
             meta["span"], meta["grid_step_w"], actions)
    return actions
