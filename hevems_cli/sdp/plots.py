"""Figures of the driver model: its transition matrix and its key-off probabilities per state."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hevems_cli.plots import _save, plt
from hevems_cli.sdp.driver_model import DriverModel


def plot_transitions(model: DriverModel, path: Path, title: str = "") -> Path:
    """Left: P(w' | w) (log colour, states ordered speed-major); right: visits and p_end on the
    (speed, second axis) grid."""
    g = model.grid
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4.6))
    with np.errstate(divide="ignore"):
        im = ax0.imshow(np.log10(model.P), cmap="viridis", vmin=-4, vmax=0, interpolation="nearest")
    fig.colorbar(im, ax=ax0, label="log10 P(next | state)")
    ticks = np.arange(0, g.n, g.n_x)
    ax0.set_xticks(ticks, [f"{v:.0f}" for v in g.speed_centres()], fontsize=6)
    ax0.set_yticks(ticks, [f"{v:.0f}" for v in g.speed_centres()], fontsize=6)
    second = "power demand" if g.kind == "vp" else "acceleration"
    scale, unit = (1000.0, "kW") if g.kind == "vp" else (1.0, "m/s^2")
    step, top = (g.power_step_w, g.power_max_w) if g.kind == "vp" else (g.accel_step_mps2, g.accel_max_mps2)
    ax0.set_xlabel(f"next state (speed bin, m/s; {second} within)")
    ax0.set_ylabel("state")
    pend = model.p_end.reshape(g.n_speed, g.n_x).T
    im1 = ax1.imshow(pend, origin="lower", aspect="auto", cmap="magma",
                     extent=(-0.5 * g.speed_step_mps, g.speed_max_mps + 0.5 * g.speed_step_mps,
                             (-top - 0.5 * step) / scale, (top + 0.5 * step) / scale))
    fig.colorbar(im1, ax=ax1, label="p_end (key-off after the step)")
    vi, aj = g.split(np.arange(g.n))
    seen = model.visits > 0
    ax1.scatter(g.speed_centres()[vi[seen]], g.x_centres()[aj[seen]] / scale, s=4 + 40 * model.visits[seen]
                / max(1.0, model.visits.max()), c="c", label="visited (size: visits)")
    ax1.set_xlabel("speed [m/s]")
    ax1.set_ylabel(f"{second} [{unit}]")
    ax1.legend(loc="upper right", fontsize=7)
    fig.subplots_adjust(wspace=0.5)
    fig.suptitle(title or f"Driver model: {len(model.trips)} trips, {int(model.visits.sum())} steps")
    return _save(fig, Path(path))
