"""The catalog at a glance (PNG): trip distance and duration per source."""

from __future__ import annotations

from pathlib import Path

import pandas as pd


def plot_catalog(catalog: pd.DataFrame, path: Path) -> Path:
    # matplotlib costs ~0.3 s of start-up (measured): only an ingest that draws pays it
    from hevems_cli.plots import _save, plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for src, grp in catalog.groupby("source"):
        axes[0].hist(grp["distance_km"], bins=30, alpha=0.6, label=f"{src} ({len(grp)})")
        axes[1].scatter(grp["duration_s"] / 60.0, grp["mean_speed_kmh"], s=10, alpha=0.7, label=src)
    axes[0].set_xlabel("trip distance [km]")
    axes[0].set_ylabel("trips")
    axes[0].legend()
    axes[1].set_xlabel("trip duration [min]")
    axes[1].set_ylabel("mean speed [km/h]")
    fig.suptitle("Ingested trips")
    return _save(fig, path)
