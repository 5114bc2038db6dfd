"""fleet.png: the distribution over trips of % of DP and of the final SoC, one box a method (the
trips as points over it), the SoC_0 +- tolerance band shaded (`hevems_cli.evaluation.fleet`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hevems_cli.evaluation.figures import colours
from hevems_cli.plots import _save, plt


def _panel(ax, names: list[str], values: list[list[float]], col: dict[str, str]) -> None:
    rng = np.random.default_rng(0)  # the points' vertical jitter only
    keep = [i for i, v in enumerate(values) if v]
    if keep:
        ax.boxplot([values[i] for i in keep], positions=keep, orientation="horizontal", widths=0.6, showfliers=False,
                   medianprops={"color": "k"})
    for i, v in enumerate(values):
        ax.scatter(v, i + rng.uniform(-0.18, 0.18, len(v)), s=16, alpha=0.6, color=col[names[i]],
                   edgecolors="none", zorder=3)
    ax.set_yticks(range(len(names)), names)
    ax.invert_yaxis()
    ax.grid(axis="x", alpha=0.3)


def fleet_figure(per_trip: dict[str, dict[str, dict]], path: Path, soc_initial: float, soc_tol: float,
                 title: str = "") -> Path:
    """Left: % of DP per method over the trips (DP itself left out: 100 by construction); right:
    the final SoC per method, SoC_0 dashed and SoC_0 +- soc_tol shaded."""
    names = list(dict.fromkeys(n for rows in per_trip.values() for n in rows))
    col = colours(names)

    def vals(name, key):
        return [r[name][key] for r in per_trip.values() if name in r and r[name][key] is not None]

    pct_names = [n for n in names if n != "dp"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 0.5 * len(names) + 2.2), constrained_layout=True)
    _panel(a1, pct_names, [vals(n, "pct_of_dp") for n in pct_names], col)
    a1.axvline(100.0, color="k", lw=0.8, ls=":")
    a1.set_xlabel("% of DP (SoC-corrected fuel economy, DP = 100)")
    _panel(a2, names, [vals(n, "soc_final") for n in names], col)
    a2.axvspan(soc_initial - soc_tol, soc_initial + soc_tol, color="tab:green", alpha=0.12, lw=0)
    a2.axvline(soc_initial, color="k", lw=0.8, ls="--")
    a2.set_xlabel(f"final SoC (SoC_0 = {soc_initial:g}, band +-{soc_tol:g})")
    fig.suptitle(title or f"{len(per_trip)} trips: one point a trip, boxes = quartiles, whiskers 1.5 IQR")
    return _save(fig, path)
