"""The charge-sustaining rule-based baseline (SPEC §5).

Engine on when the wheel demand exceeds `p_on_w` or SoC is below `soc_low`; then it delivers
P_d + k_soc_w * (soc_target - SoC) on the optimal operating line (clipped to [0, P_max]); off
otherwise. The model projects a request it cannot serve to the nearest feasible engine power.
"""

from __future__ import annotations

from hevems_cli.model.api import CycleSteps


def rule_engine_power_w(pd_w: float, soc: float, p_on_w: float, soc_low: float, soc_target: float,
                        k_soc_w: float, pe_max_w: float) -> float:
    if pd_w > p_on_w or soc < soc_low:
        return min(max(pd_w + k_soc_w * (soc_target - soc), 0.0), pe_max_w)
    return 0.0


def rule_policy(cfg, steps: CycleSteps, pe_max_w: float):
    """`policy(k, soc) -> P_e` for `hevems_cli.model.api.rollout`."""

    def policy(k: int, soc: float) -> float:
        return rule_engine_power_w(float(steps.p_demand_w[k]), soc, cfg.p_on_w, cfg.soc_low,
                                   cfg.soc_target, cfg.k_soc_w, pe_max_w)

    return policy
