"""Figures people look at (PNG): SoC trajectories and the engine/battery power split.

`render_deferred` draws the figures a background-tracked stage left to its recorder
(`JournalRun.defer_figure`): the stage itself then never imports matplotlib (0.45 s)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    fig.savefig(tmp, dpi=110, bbox_inches="tight")
    plt.close(fig)
    tmp.replace(path)
    return path


def plot_soc(trajectories: dict[str, pd.DataFrame], path: Path, title: str = "") -> Path:
    """SoC over time of several methods on one axis (seed Fig. 4, 7, 9)."""
    fig, ax = plt.subplots(figsize=(9, 3.8))
    for name, df in trajectories.items():
        t = list(df["time_s"]) + [float(df["time_s"].iloc[-1]) + 1.0]
        soc = [float(df["soc"].iloc[0])] + list(df["soc_next"])
        ax.plot(t, soc, label=name, lw=1.3)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("SoC [-]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "State of charge")
    return _save(fig, path)


def plot_power_split(trajectories: dict[str, pd.DataFrame], path: Path, title: str = "") -> Path:
    """Engine and battery power of one or more methods over time (seed Fig. 5)."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for name, df in trajectories.items():
        axes[0].plot(df["time_s"], df["p_engine_w"] / 1000.0, lw=1.0, label=name)
        axes[1].plot(df["time_s"], df["p_battery_w"] / 1000.0, lw=1.0, label=name)
    axes[0].set_ylabel("engine power [kW]")
    axes[1].set_ylabel("battery power [kW]")
    axes[1].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_title(title or "Power split between engine and battery")
    return _save(fig, path)


FIGURES = {"soc": plot_soc, "power_split": plot_power_split}  # what a journal may defer, by name


def render_deferred(figures: list[dict]) -> list[str]:
    """Draw each deferred figure {'plot', 'data' (a trajectory parquet), 'label', 'path', 'title'};
    returns one line per figure that could not be drawn (its data gone or damaged)."""
    problems = []
    for spec in figures:
        try:
            trajectory = pd.read_parquet(spec["data"])
            FIGURES[spec["plot"]]({spec["label"]: trajectory}, Path(spec["path"]), spec["title"])
        except (OSError, ValueError, KeyError) as exc:
            problems.append(f"{spec.get('path')}: not drawn ({type(exc).__name__}: {exc})")
    return problems
