"""The deployed policy of a training run scored on trips it never saw (a split's held-out trips;
`train.held_out_eval`): per trip the seed's Eq. 10 cost and the SoC-corrected fuel against DP's,
as the training cycles are scored at the end of training (`results.policy_rollouts`), then the
median and the worst over trips. These `held_out.*` summary keys are what a hyper-parameter
search optimises (`optimized_metric`, docs/train.md)."""

from __future__ import annotations

import dataclasses
import statistics

from hevems_cli.agents.data import build_training_data
from hevems_cli.agents.results import policy_rollouts
from hevems_cli.dp.soc_correction import pct_of_dp


def held_out_scores(cfg, policy, trips) -> dict:
    """`held_out.*` figures of `policy` on `trips` (names as for train.cycles; DP cached)."""
    held_cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, cycles=list(trips)), split=None)
    td = build_training_data(held_cfg, need_expert=False)
    rows, _ = policy_rollouts(held_cfg, td, policy)
    cost = [r["cost_g"] for r in rows]
    pct = [pct_of_dp(r["fuel_corrected_g"], r["dp_fuel_g"]) for r in rows]
    pct = [float("nan") if x is None else x for x in pct]
    cost_pct = [100.0 * r["dp_cost_g"] / r["cost_g"] for r in rows]
    return {"held_out.trips": len(rows),
            "held_out.median_cost_total": statistics.median(cost),
            "held_out.worst_cost_total": max(cost),
            "held_out.median_pct_of_dp": statistics.median(pct),
            "held_out.worst_pct_of_dp": min(pct),
            "held_out.median_cost_pct_of_dp": statistics.median(cost_pct),
            "held_out.infeasible_steps": int(sum(r["infeasible_steps"] for r in rows))}
