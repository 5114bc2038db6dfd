"""Adaptive ECMS, the equivalent-consumption minimisation strategy (Paganelli et al. 2002; Onori,
Serrao & Rizzoni 2016), as a baseline beside DP and the rule (docs/controllers.md).

At every step, from the actual SoC, the engine power is

    P_e* = argmin over {0, grid_step_w, 2 grid_step_w, ..., P_max} of  fuel_g(P_e) - lambda * dSoC(P_e)

over the powers the model can serve at that SoC (`powertrain.step_outcome`, the same kernel every
controller and DP use), with the adaptive equivalence factor (g per unit SoC)

    lambda = lambda_0 + k_p * (SoC_ref - SoC - kinetic_fraction * m v^2 / (2 Q V_oc))
             + k_window * (max(soc_low - SoC, 0) - max(SoC - soc_high, 0)).

lambda_0 comes from vehicle data (`model.equivalence_factor.engine_g_per_soc`), from DP's fuel-final-SoC
slope on a named cycle, or is given. `kinetic_fraction` > 0 (default 0, the textbook A-ECMS) counts
the charge a stop from the speed at the end of the step would bring back as already stored, so the
controller holds the battery lower at speed and has room for the regeneration to come (a
velocity-dependent SoC reference; docs/controllers.md). With `hard_window`, candidates that would leave
[soc_low, soc_high] (or move further out when already outside) are dropped unless none is left.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from omegaconf import OmegaConf

from hevems_cli.configs.common import CycleConfig
from hevems_cli.cycles import Cycle, load_cycle
from hevems_cli.dp import fuel_vs_final_soc, tradeoff_slope
from hevems_cli.errors import HevError
from hevems_cli.model import powertrain
from hevems_cli.model.api import CycleSteps, prepare_steps
from hevems_cli.model.equivalence_factor import ecms_engine_power, engine_g_per_soc, kinetic_soc_per_m2ps2
from hevems_cli.paths import CONF_DIR

__all__ = ["ecms_engine_power", "ecms_lambda", "ecms_policy", "resolve_lambda0"]

LAMBDA0_SOURCES = ("vehicle", "dp", "value")


@njit(cache=True)
def ecms_lambda(soc, lambda0, k_p, soc_ref, k_window, soc_low, soc_high):
    """The adaptive equivalence factor (g per unit SoC) at `soc`."""
    lam = lambda0 + k_p * (soc_ref - soc)
    if soc < soc_low:
        lam += k_window * (soc_low - soc)
    elif soc > soc_high:
        lam -= k_window * (soc - soc_high)
    return lam


def dp_lambda0_g_per_soc(pt, cycle: Cycle, problem, dp_cfg, offsets) -> float:
    """DP's fuel-final-SoC slope (g per unit SoC) on `cycle`, final SoC pinned at SoC_0 + offsets.

    The only use of the DP reference in this module (kept in one function so it can be re-pointed).
    """
    steps = prepare_steps(pt, cycle, problem.trace_miss)
    finals = [problem.soc_initial + float(o) for o in offsets]
    slope = tradeoff_slope(fuel_vs_final_soc(pt, steps, problem, dp_cfg, finals, progress=False))
    if not math.isfinite(slope) or slope <= 0.0:
        raise HevError(f"ecms.lambda0_cycle: DP's fuel-final-SoC slope on '{cycle.name}' is {slope} "
                       f"(need two reachable final SoCs among offsets {list(offsets)})")
    return slope


def named_cycle(name: str) -> Cycle:
    """A cycle by the name `cycle=NAME` accepts (conf/cycle/NAME.yaml: standard or catalog trip)."""
    yaml = CONF_DIR / "cycle" / f"{name}.yaml"
    if not yaml.exists():
        return Cycle.standard(name)
    return load_cycle(OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(CycleConfig), OmegaConf.load(yaml))))


def check_ecms_config(cfg) -> None:
    """One-line errors for values the controller cannot use."""
    if cfg.lambda0_source not in LAMBDA0_SOURCES:
        raise HevError(f"ecms.lambda0_source: '{cfg.lambda0_source}' is not one of {', '.join(LAMBDA0_SOURCES)}")
    if cfg.lambda0_source == "value" and not (cfg.lambda0_g_per_soc is not None and cfg.lambda0_g_per_soc > 0):
        raise HevError(f"ecms.lambda0_g_per_soc: must be > 0 with lambda0_source=value, got {cfg.lambda0_g_per_soc}")
    if not (cfg.grid_step_w > 0 and math.isfinite(cfg.grid_step_w)):
        raise HevError(f"ecms.grid_step_w: must be > 0, got {cfg.grid_step_w}")
    if not 0.0 <= cfg.kinetic_fraction <= 1.0:
        raise HevError(f"ecms.kinetic_fraction: must lie in [0, 1], got {cfg.kinetic_fraction}")
    for key in ("k_p", "k_window"):
        if not getattr(cfg, key) >= 0:
            raise HevError(f"ecms.{key}: must be >= 0, got {getattr(cfg, key)}")
    if not 0.0 <= cfg.soc_low < cfg.soc_high <= 1.0:
        raise HevError(f"ecms.soc_low, ecms.soc_high: need 0 <= soc_low < soc_high <= 1, "
                       f"got {cfg.soc_low}, {cfg.soc_high}")
    if cfg.lambda0_source == "dp" and len(cfg.lambda0_dp_offsets) < 2:
        raise HevError(f"ecms.lambda0_dp_offsets: need at least two final-SoC offsets, got {cfg.lambda0_dp_offsets}")


def resolve_lambda0(cfg, pt, problem) -> float:
    """lambda_0 in g per unit SoC from `cfg.lambda0_source` (vehicle | dp | value)."""
    check_ecms_config(cfg)
    if cfg.lambda0_source == "vehicle":
        return engine_g_per_soc(pt)
    if cfg.lambda0_source == "value":
        return float(cfg.lambda0_g_per_soc)
    try:
        cycle = named_cycle(cfg.lambda0_cycle)
    except HevError as e:
        raise HevError(f"ecms.lambda0_cycle: {e}") from None
    return dp_lambda0_g_per_soc(pt, cycle, problem, cfg.dp, cfg.lambda0_dp_offsets)


def ecms_policy(cfg, pt, steps: CycleSteps, problem):
    """`policy(k, soc) -> P_e` for `hevems_cli.model.api.rollout` (same shape as `rule_policy`).

    `cfg` is an `EcmsConfig`, `problem` a `ProblemConfig` (SoC_ref; SoC_0 and the cost for
    lambda0_source=dp). The chosen power is feasible at the actual SoC, so the rollout's
    projection keeps it; `policy.lambda0_g_per_soc` records the lambda_0 used.
    """
    lambda0 = resolve_lambda0(cfg, pt, problem)
    args = (float(cfg.k_p), float(problem.soc_ref), float(cfg.k_window), float(cfg.soc_low), float(cfg.soc_high))
    grid, hard = float(cfg.grid_step_w), bool(cfg.hard_window)
    vbar, force, pd_, dt = steps.vbar_mps, steps.force_n, steps.p_demand_w, steps.dt_s
    # the price's feedback sees SoC plus the charge a stop from the step's end speed brings back
    kinetic_price = float(cfg.k_p) * float(cfg.kinetic_fraction) * kinetic_soc_per_m2ps2(pt) * steps.v1_mps ** 2
    out = np.zeros(powertrain.SPLIT_FIELDS)

    def policy(k: int, soc: float) -> float:
        lam = ecms_lambda(soc, lambda0, *args) - kinetic_price[k]
        pe = ecms_engine_power(pt, vbar[k], force[k], pd_[k], dt[k], soc, lam, grid, hard,
                               args[3], args[4], out)
        return max(pe, 0.0)

    policy.lambda0_g_per_soc = lambda0
    return policy
