"""The seed's evaluation figures as PNG: SoC of all methods (Fig. 7/9), a policy's power split
against DP (Fig. 5), total reward per episode (Fig. 8), engine operating points on the BSFC map
(Fig. 10). SoC and power split reuse `hevems_cli.plots`; the other two live here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from cycler import cycler

from hevems_cli.dp.soc_correction import DPReference
from hevems_cli.evaluation.baselines import BASELINES
from hevems_cli.evaluation.scoring import engine_bsfc_mean_gpkwh
from hevems_cli.model.build import RPM
from hevems_cli.plots import _save, plot_power_split, plot_soc, plt

# one colour per method everywhere: each baseline its own (DP black, rule grey), policies in turn
_FIXED = {b.name: b.colour for b in BASELINES.values()}
_CYCLE = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive"]


def colours(names) -> dict[str, str]:
    out, i = {}, 0
    for n in names:
        if n in _FIXED:
            out[n] = _FIXED[n]
        else:
            out[n] = _CYCLE[i % len(_CYCLE)]
            i += 1
    return out


def _same_colours(names, all_names=None):
    """`hevems_cli.plots` draws with the colour cycle: make it follow `colours`, so a method has one
    colour in every figure."""
    col = colours(all_names or names)
    return plt.rc_context({"axes.prop_cycle": cycler(color=[col[n] for n in names])})


def soc_figure(trajectories: dict[str, pd.DataFrame], path: Path, cycle: str, seed_fig: str = "Fig. 7/9") -> Path:
    """Seed Fig. 7/9 (Fig. 4 on UDDS): SoC of every method on one axis."""
    with _same_colours(list(trajectories)):
        return plot_soc(trajectories, path, f"SoC of each method on {cycle} (seed {seed_fig})")


def power_split_figure(name: str, traj: pd.DataFrame, dp_traj: pd.DataFrame, path: Path, cycle: str,
                       all_names=None) -> Path:
    """Seed Fig. 5: engine and battery power of one policy against DP."""
    names = ["dp", name]
    with _same_colours(names, all_names or names):
        return plot_power_split({"dp": dp_traj, name: traj}, path,
                                f"Engine and battery power: {name} against DP on {cycle} (seed Fig. 5)")


def moving_average(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over up to `window` episodes (the first points average what exists)."""
    y = np.asarray(y, float)
    c = np.cumsum(np.insert(y, 0, 0.0))
    idx = np.arange(1, len(y) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def reward_figure(curves: dict[str, tuple[np.ndarray, np.ndarray]], path: Path) -> Path:
    """Seed Fig. 8: total reward of each training episode per agent (episode, reward). Left: every
    episode; right: the same curves after the first quarter of training, on their own scale (early
    exploration episodes are often orders of magnitude worse and would flatten the rest)."""
    fig, (ax, az) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw={"width_ratios": [1, 1.2]})
    col = colours(curves)
    last = max((float(np.max(ep)) for ep, _ in curves.values() if len(ep)), default=1.0)
    cut = float(np.ceil(0.25 * last))
    zoom_vals: list[float] = []
    for name, (ep, r) in curves.items():
        ep, r = np.asarray(ep, float), np.asarray(r, float)
        if len(r) == 0:
            continue
        w = max(1, len(r) // 20)
        zoom_vals += list(r[ep > cut])
        for axis, keep in ((ax, np.ones(len(ep), bool)), (az, ep > cut)):
            if not keep.any():
                continue
            if w > 1:
                axis.plot(ep[keep], r[keep], color=col[name], lw=0.6, alpha=0.35)
                axis.plot(ep[keep], moving_average(r, w)[keep], color=col[name], lw=1.6,
                          label=f"{name} ({w}-episode mean)")
            else:
                axis.plot(ep[keep], r[keep], color=col[name], lw=1.4, marker="o", ms=3, label=name)
    if not curves:
        ax.text(0.5, 0.5, "no learning curves found in the train runs", ha="center", va="center",
                transform=ax.transAxes)
    if len(zoom_vals) >= 2:  # robust limits: a few outlying episodes may fall off the zoom
        lo, hi = np.percentile(zoom_vals, 5), np.max(zoom_vals)
        pad = 0.08 * max(hi - lo, 1e-9)
        az.set_ylim(lo - pad, hi + pad)
    ax.set_title("every episode", fontsize=10)
    az.set_title(f"after episode {cut:.0f} (zoom; worst 5 % of points may be off-scale)", fontsize=10)
    for axis in (ax, az):
        axis.set_xlabel("training episode [-]")
        axis.grid(alpha=0.3)
    ax.set_ylabel("total reward per episode [−g / reward_scale_g]")
    if curves:
        az.legend(loc="lower right", fontsize=8)
    fig.suptitle("Total reward per training episode, reward = −Eq. 10 cost (seed Fig. 8)")
    return _save(fig, path)


def _bsfc_grid(pt):
    nw, nt = pt.bsfc_gpkwh.shape
    w = pt.bsfc_w0 + pt.bsfc_dw * np.arange(nw)
    t = pt.bsfc_t0 + pt.bsfc_dt * np.arange(nt)
    return w, t, np.asarray(pt.bsfc_gpkwh, float)


def operating_line(pt) -> tuple[np.ndarray, np.ndarray]:
    """The model's optimal operating line as (speed rad/s, torque N*m), engine on (P > 0)."""
    p = pt.line_p0 + pt.line_dp * np.arange(len(pt.line_speed_radps))
    w = np.asarray(pt.line_speed_radps, float)
    on = p > 0
    return w[on], p[on] / w[on]


def max_torque_curve(pt) -> tuple[np.ndarray, np.ndarray]:
    w = pt.tmax_w0 + pt.tmax_dw * np.arange(len(pt.tmax_nm))
    keep = (w >= pt.we_min_radps - 1e-9) & (w <= pt.we_max_radps + 1e-9)
    return w[keep], np.minimum(np.asarray(pt.tmax_nm, float)[keep], pt.te_max_map_nm)


def operating_points_figure(pt, trajectories: dict[str, pd.DataFrame], path: Path, cycle: str) -> Path:
    """Seed Fig. 10: engine-on operating points of each method over the BSFC map (one panel each),
    with the maximum-torque curve and the optimal operating line."""
    names = list(trajectories)
    ncol = min(3, max(1, len(names)))
    nrow = max(1, int(np.ceil(len(names) / ncol)))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.8 * nrow), sharex=True, sharey=True,
                             squeeze=False)
    w, t, bsfc = _bsfc_grid(pt)
    wl, tl = operating_line(pt)
    wm, tm = max_torque_curve(pt)
    # mask the map above the torque limit, where the engine cannot run
    tlim = np.interp(w, wm, tm, left=np.nan, right=np.nan)
    z = np.where(t[None, :] <= tlim[:, None] + 1e-9, bsfc, np.nan).T
    levels = [225, 230, 240, 250, 260, 280, 300, 350, 400, 500]
    col = colours(names)
    for i, ax in enumerate(axes.flat):
        if i >= len(names):
            ax.set_visible(False)
            axes.flat[i - ncol].xaxis.set_tick_params(labelbottom=True)
            continue
        name = names[i]
        df = trajectories[name]
        ax.contourf(w / RPM, t, z, levels=[0, 230, 240, 250], colors=["#a6d96a", "#d9ef8b", "#f4f9d8"],
                    alpha=0.8)
        cs = ax.contour(w / RPM, t, z, levels=levels, colors="0.5", linewidths=0.6)
        ax.clabel(cs, fontsize=6, fmt="%d")
        ax.plot(wm / RPM, tm, color="k", lw=1.2, label="max torque")
        ax.plot(wl / RPM, tl, color="tab:red", lw=0.7, alpha=0.7, label="optimal operating line")
        on = df["p_engine_w"].to_numpy(float) > 0
        bsfc_mean = engine_bsfc_mean_gpkwh(df)
        lab = f"{name}: {int(on.sum())} s on" + (f", {bsfc_mean:.0f} g/kWh mean" if bsfc_mean else "")
        ax.scatter(df["engine_speed_radps"].to_numpy(float)[on] / RPM, df["engine_torque_nm"].to_numpy(float)[on],
                   s=16, alpha=0.35, color=col[name], edgecolors="none", zorder=3, label=lab)
        ax.set_title(name, fontsize=10)
        ax.set_xlim(0.9 * pt.we_min_radps / RPM, 1.02 * pt.we_max_radps / RPM)
        ax.set_ylim(0, 1.05 * pt.te_max_map_nm)
        ax.grid(alpha=0.25)
        ax.legend(loc="lower right", fontsize=7)
        if i % ncol == 0:
            ax.set_ylabel("engine torque [N·m]")
        if i // ncol == nrow - 1 or i + ncol >= len(names):
            ax.set_xlabel("engine speed [rpm]")
    fig.suptitle(f"Engine operating points over the BSFC map on {cycle} (seed Fig. 10); contours in g/kWh, "
                 "shaded below 250 g/kWh")
    return _save(fig, path)


def correction_figure(ref: DPReference, methods: dict[str, dict], path: Path, cycle: str) -> Path:
    """DP's fuel-final-SoC curve, the constant-factor line through F(SoC_0), and each method's
    (final SoC, fuel): the two SoC corrections at a glance."""
    fig, ax = plt.subplots(figsize=(8, 4.4))
    s, f = ref.curve.soc_final, ref.curve.fuel_g
    ax.plot(s, f, "k-o", ms=3.5, lw=1.3, label="DP optimum with final SoC pinned, F(SoC_N)")
    f0 = ref.curve.fuel_at(ref.soc_initial)
    xs = np.array([s[0], s[-1]])
    ax.plot(xs, f0 + (xs - ref.soc_initial) * ref.g_per_soc, color="tab:red", ls="--", lw=1.1,
            label=f"constant factor {ref.g_per_soc:.0f} g/SoC through F(SoC_0)")
    col = colours(methods)
    for name, m in methods.items():
        ax.scatter([m["soc_final"]], [m["fuel_g"]], color=col[name], s=36, zorder=3, label=f"{name} (as driven)")
    ax.axvline(ref.soc_initial, color="0.5", lw=0.8, ls=":")
    ax.set_xlabel("final SoC [-]")
    ax.set_ylabel("fuel over the cycle [g]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title(f"SoC correction on {cycle}: DP's fuel-final-SoC trade-off")
    return _save(fig, path)
