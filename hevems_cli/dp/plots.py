"""The DP's own figure: optimal fuel against final SoC (the SoC-correction curve)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hevems_cli.plots import _save, plt


def plot_tradeoff(df: pd.DataFrame, slope_g_per_soc: float, path: Path, title: str = "") -> Path:
    ok = df[df["feasible"]]
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.plot(ok["soc_final"], ok["fuel_g"], "o-", lw=1.3, label="DP, SoC_N pinned")
    if np.isfinite(slope_g_per_soc) and len(ok) >= 2:
        x = np.linspace(ok["soc_final"].min(), ok["soc_final"].max(), 2)
        b = float(np.mean(ok["fuel_g"]) - slope_g_per_soc * np.mean(ok["soc_final"]))
        ax.plot(x, b + slope_g_per_soc * x, "--", lw=1.0, label=f"fit: {slope_g_per_soc:.0f} g per unit SoC")
    ax.set_xlabel("final SoC [-]")
    ax.set_ylabel("fuel [g]")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or "Optimal fuel vs final SoC")
    return _save(fig, path)
