"""What runs between rounds of the training loop: greedy evaluation, the progress bar and
checkpoints (MLflow metric logging is the stage's: `hevems_pipelines.train.MetricLogging`)."""

from __future__ import annotations

import math
import os
from pathlib import Path

from tqdm import tqdm

from hevems_cli.agents.checkpoint import save_checkpoint
from hevems_cli.agents.loop import Callback, Session
from hevems_cli.agents.results import greedy_eval, totals
from hevems_cli.metrics import CHARGE_SUSTAINING_SOC


def crossed(every: int, before: int, after: int) -> bool:
    """Whether a multiple of `every` episodes was reached in (before, after]."""
    return after // every > before // every


class GreedyEvaluation(Callback):
    """Every `train.eval_every` episodes and after the last: the actor alone on all training
    cycles; its totals go to the curve's last row as `eval_*`, the first episodes within
    5 / 3 % of DP (final SoC inside the correction's range) to `state.reached`, and the
    evaluation with the smallest gap among those within +-0.02 of SoC_0 on every cycle, with the
    deployed network's weights, to `state.best` (the smallest Eq. 10 cost: `state.best_cost`)."""

    def on_round_end(self, s: Session, before: int) -> None:
        t, st = s.cfg.train, s.state
        if not (crossed(t.eval_every, before, st.episode) or st.episode >= t.episodes):
            return
        rows = greedy_eval(s.agent, s.td, s.spec, s.cfg)
        ev = totals(rows)
        st.curve[-1].update({f"eval_{k}": v for k, v in ev.items()})
        for pct in (5, 3):
            key = f"{pct}pct"
            if key not in st.reached and ev["gap_to_dp_pct"] <= pct and ev["soc_in_range"]:
                st.reached[key] = {"episode": st.episode, "wall_s": st.wall_s}
        sustains = all(abs(r["soc_final"] - s.cfg.problem.soc_initial) <= CHARGE_SUSTAINING_SOC for r in rows)
        if not sustains:
            return
        cost = -ev["total_reward"]  # the unshaped reward: minus the seed's Eq. 10 cost
        better_gap = ev["gap_to_dp_pct"] < st.best.get("gap_to_dp_pct", math.inf)  # NaN (dead end) never
        better_cost = cost < st.best_cost.get("cost_total", math.inf)
        if better_gap or better_cost:
            weights = {k: v.detach().clone() for k, v in s.agent.export()[0].state_dict().items()}
            if better_gap:
                st.best = {"episode": st.episode, "gap_to_dp_pct": ev["gap_to_dp_pct"], "weights": weights}
            if better_cost:
                st.best_cost = {"episode": st.episode, "cost_total": cost, "weights": weights}


class ProgressBar(Callback):
    """tqdm over episodes (off with HEV_NO_PROGRESS); shows the last greedy evaluation."""

    def on_start(self, s: Session) -> None:
        t = s.cfg.train
        self.bar = tqdm(total=t.episodes, initial=min(s.state.episode, t.episodes), unit="ep",
                        desc=f"train {s.cfg.agent.name}", disable=bool(os.environ.get("HEV_NO_PROGRESS")),
                        dynamic_ncols=True)

    def on_round_end(self, s: Session, before: int) -> None:
        self.bar.update(s.state.episode - before)
        last = s.state.curve[-1]
        if "eval_gap_to_dp_pct" in last:
            self.bar.set_postfix(gap=f"{last['eval_gap_to_dp_pct']:.2f}%", reward=f"{last['eval_total_reward']:.1f}")

    def on_end(self, s: Session, stopped_early: bool) -> None:
        self.bar.close()


class Checkpointing(Callback):
    """Every `train.checkpoint_every` episodes and at the end (also when stopped early)."""

    def __init__(self, path: Path, config: dict, run_id: str | None):
        self.path, self.config, self.run_id = Path(path), config, run_id

    def save(self, s: Session) -> None:
        save_checkpoint(self.path, s.agent, s.rng, s.state, self.config, self.run_id)

    def on_round_end(self, s: Session, before: int) -> None:
        if crossed(s.cfg.train.checkpoint_every, before, s.state.episode):
            self.save(s)

    def on_end(self, s: Session, stopped_early: bool) -> None:
        self.save(s)
