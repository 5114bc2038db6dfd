"""`hev train`: DDPG, expert-guided DDPG or DQL on one or several training cycles (docs/train.md).

The stage around `hevems_cli.agents.trainer.train`: it resolves `resume=`, adds the callbacks that
write (checkpoints) and track (MLflow metrics every `train.log_every` episodes), and writes what
the run returns: `policy/`, `learning_curve.csv|png`, `trajectory_<cycle>.parquet`,
`soc_<cycle>.png`, and their MLflow artifacts.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from hevems_cli.agents import trainer
from hevems_cli.agents.callbacks import Checkpointing
from hevems_cli.agents.checkpoint import CHECKPOINT, config_dict, load_checkpoint
from hevems_cli.agents.data import TrainingData
from hevems_cli.agents.held_out import held_out_scores
from hevems_cli.agents.loop import Callback, Session
from hevems_cli.agents.policy import save_policy
from hevems_cli.configs.train import TrainConfig
from hevems_cli.env.factor_action import action_meta
from hevems_cli.errors import StageInterrupted
from hevems_cli.io import atomic_write, write_parquet_atomic
from hevems_cli.splits import with_split_cycles
from hevems_cli.tracking import StageRun


class MetricLogging(Callback):
    """The curve's new rows to MLflow (step = episode) every `every` episodes and at the end:
    `train/<column>`, and `eval/<name>` for the greedy evaluations' `eval_<name>` columns."""

    def __init__(self, run: StageRun, every: int):
        self.run, self.every, self.logged = run, every, 0

    def flush(self, s: Session) -> None:
        curve = s.state.curve
        if not self.run.active or self.logged >= len(curve):
            return
        block = pd.DataFrame(curve[self.logged:])
        for col in block.columns:
            if col in ("episode", "cycle"):
                continue
            key = f"eval/{col[5:]}" if col.startswith("eval_") else f"train/{col}"
            self.run.log_metric_series(key, block[col].astype(float).to_numpy(), start_step=int(block["episode"].iloc[0]))
        self.logged = len(curve)

    def on_round_end(self, s: Session, before: int) -> None:
        if s.state.episode // self.every > before // self.every:
            self.flush(s)

    def on_end(self, s: Session, stopped_early: bool) -> None:
        self.flush(s)


def train(cfg: TrainConfig, out_dir: Path | None = None, run: StageRun | None = None,
          data: TrainingData | None = None) -> dict:
    """Train and write the outputs under `out_dir` (none: nothing written); returns the summary."""
    t_start = time.perf_counter()
    run = run if run is not None else StageRun()
    cfg, split = with_split_cycles(cfg)
    if split is not None:  # how `hev eval split=...` finds the policies of its fold (docs/study.md)
        run.set_tags({"hev.split": split.key, "hev.seed": str(cfg.seed)})
    checkpoint = load_checkpoint(cfg.resume, cfg) if cfg.resume else None
    if checkpoint is not None:
        run.link_upstream("resumed_from", checkpoint.get("mlflow_run_id"))
    run.set_tags({"hev.agent": cfg.agent.name})
    callbacks: list[Callback] = [MetricLogging(run, cfg.train.log_every)]
    if out_dir is not None:
        callbacks.append(Checkpointing(Path(out_dir) / CHECKPOINT, config_dict(cfg), run.run_id))
    try:
        result = trainer.train(cfg, callbacks, data, checkpoint)
    except StageInterrupted as exc:
        if out_dir is not None and (Path(out_dir) / CHECKPOINT).exists():
            run.log_artifact(Path(out_dir) / CHECKPOINT, "checkpoints")
            print(f"hev train: {exc} at the end of a round; checkpoint written, continue with "
                  f"resume={out_dir}")
        raise
    run.set_tags({"hev.training_cycles": ",".join(result.training_data.training_set.names)})
    log_expert_provenance(run, result.training_data.expert_info)
    summary = result.summary
    if split is not None and cfg.train.held_out_eval:
        summary.update(held_out_scores(cfg, result.policy, split.held_out))
    if checkpoint is not None:
        summary["resumed_from"] = str(checkpoint.get("mlflow_run_id") or checkpoint["path"])
    if result.stopped_early:
        print(f"hev train: train.max_wall_s={cfg.train.max_wall_s:g} reached after {summary['episodes']} of "
              f"{cfg.train.episodes} episodes; checkpoint written, continue with resume={out_dir or '<dir>'}")
    if out_dir is not None:
        write_outputs(cfg, result, Path(out_dir), run)
    summary["wall_s"] = time.perf_counter() - t_start
    return summary


def log_expert_provenance(run: StageRun, info: dict) -> None:
    """expert=sdp: the SDP's cache key (a tag, as the stage's other inputs) and the chain's trips (params)."""
    if not info.get("expert_sdp_cache_key"):
        return
    run.input_hash("expert_sdp", info["expert_sdp_cache_key"])
    run.log_params({"expert.sdp_cache_key": info["expert_sdp_cache_key"],
                    "expert.driver_trip_ids": ",".join(info["expert_driver_trips"])})


def write_outputs(cfg: TrainConfig, result: trainer.TrainResult, out_dir: Path, run: StageRun) -> None:
    name = str(cfg.agent.name)
    pdir = save_policy(out_dir / "policy", result.agent, name, list(cfg.agent.hidden), result.spec, config_dict(cfg),
                       action_meta(cfg.env, result.training_data.pt))
    curve = result.curve
    atomic_write(out_dir / "learning_curve.csv", lambda q: curve.to_csv(q, index=False))
    files = [out_dir / "learning_curve.csv"]
    for cycle, traj in result.trajectories.items():
        files.append(write_parquet_atomic(traj, out_dir / f"trajectory_{cycle}.parquet",
                                          {"cycle": cycle, "agent": name, "policy": "greedy actor"}))
    if cfg.train.plots and len(curve):
        from hevems_cli.plots import plot_soc  # matplotlib (~0.9 s of CPU) only where a figure is drawn

        names = ", ".join(result.training_data.training_set.names)
        files.append(plot_curve(curve, out_dir / "learning_curve.png", f"{name} on {names} (seed {cfg.seed})"))
        for ref in result.training_data.refs:
            series = {name: result.trajectories[ref.name]}
            if ref.dp_trajectory is not None:
                series["DP"] = ref.dp_trajectory
            files.append(plot_soc(series, out_dir / f"soc_{ref.name}.png", f"SoC on {ref.name}"))
    run.log_artifacts(pdir, "policy")
    for f in files:
        run.log_artifact(f, "plots" if f.suffix == ".png" else None)
    run.log_artifact(out_dir / CHECKPOINT, "checkpoints")


def plot_curve(curve: pd.DataFrame, path: Path, title: str) -> Path:
    """Return per episode (seed's and shaped) above, the gap to DP (greedy and training) below."""
    from hevems_cli.plots import _save, plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax1.plot(curve["episode"], curve["total_reward"], lw=0.8, color="tab:blue", label="total reward (seed Eq. 10)")
    if "shaped_return" in curve and not np.allclose(curve["shaped_return"], curve["total_reward"]):
        ax1.plot(curve["episode"], curve["shaped_return"], lw=0.8, color="tab:orange",
                 label="return of the training signal (shaped)")
    ax1.set_ylabel("per episode [g of cost]")
    ax1.grid(alpha=0.3)
    ax1.legend(loc="best", fontsize=8)
    ax1.set_title(title)
    ev = curve.dropna(subset=["eval_gap_to_dp_pct"]) if "eval_gap_to_dp_pct" in curve else curve.iloc[:0]
    if len(ev):
        ax2.plot(ev["episode"], ev["eval_gap_to_dp_pct"], lw=1.0, color="tab:red", label="greedy actor")
    ax2.plot(curve["episode"], curve["gap_to_dp_pct"], lw=0.6, color="tab:gray", alpha=0.7, label="training episode")
    for y in (5.0, 3.0):
        ax2.axhline(y, ls="--", lw=0.7, color="k")
    ax2.set_ylabel("gap to DP [%] (SoC-corrected)")
    ax2.set_xlabel("episode")
    ax2.set_yscale("symlog", linthresh=10.0)
    ax2.grid(alpha=0.3)
    ax2.legend(loc="best", fontsize=8)
    return _save(fig, path)


def run(cfg: TrainConfig, out_dir: Path, run: StageRun) -> dict:
    summary = train(cfg, out_dir, run)
    gap = summary["gap_to_dp_pct"]
    print(f"{summary['agent']} on {summary['training_cycles']}: {summary['episodes']} episodes, "
          f"{summary['updates']} updates in {summary['train_wall_s']:.1f} s; greedy actor "
          f"{summary['fuel_g']:.1f} g, SoC {cfg.problem.soc_initial:.3f} -> {summary['soc_final']:.3f}, "
          f"corrected {summary['fuel_corrected_g']:.1f} g vs DP {summary['dp_fuel_g']:.1f} g "
          f"({gap:+.2f} %); policy in {out_dir / 'policy'}")
    return summary
