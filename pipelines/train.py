"""`hev train`: DDPG, expert-guided DDPG or DQL on one or several training cycles (docs/train.md)."""

from __future__ import annotations

from pathlib import Path

from hevems_cli.agents.train import train
from hevems_cli.configs.train import TrainConfig
from hevems_cli.tracking import StageRun


def run(cfg: TrainConfig, out_dir: Path, run: StageRun) -> dict:
    summary = train(cfg, out_dir, run)
    gap = summary["gap_to_dp_pct"]
    print(f"{summary['agent']} on {summary['training_cycles']}: {summary['episodes']} episodes, "
          f"{summary['updates']} updates in {summary['train_wall_s']:.1f} s; greedy actor "
          f"{summary['fuel_g']:.1f} g, SoC {cfg.problem.soc_initial:.3f} -> {summary['soc_final']:.3f}, "
          f"corrected {summary['fuel_corrected_g']:.1f} g vs DP {summary['dp_fuel_g']:.1f} g "
          f"({gap:+.2f} %); policy in {out_dir / 'policy'}")
    return summary
