"""The report of a cross-validated study (docs/study.md): the rows of every fold's evaluation
(`fold_trips.csv`: one per held-out trip and method) aggregated per method.

A run is one (method, fold, seed): a policy trained on one fold with one seed, or a baseline on one
fold (no seed). Its figure is the median over the fold's held-out trips; per method the table gives
the median, the worst and the spread (max - min) of those figures over its runs, for % of DP
(SoC-corrected fuel, higher is better, DP = 100) and the seed's Eq. 10 cost (lower is better)."""

from __future__ import annotations

import pandas as pd

from hevems_cli.plots import _save, plt

METRICS = (("pct_of_dp", "% of DP", min), ("cost_total", "Eq. 10 cost [g]", max))  # (key, label, worst)


def per_run(trips: pd.DataFrame) -> pd.DataFrame:
    """One row per (method, fold, seed): the median over the fold's held-out trips."""
    t = trips.assign(seed=trips["seed"].fillna(-1).astype(int))
    g = t.groupby(["agent", "fold", "seed"], sort=False)
    out = g[[k for k, _, _ in METRICS]].median().reset_index()
    out["trips"] = g.size().to_numpy()
    return out.rename(columns={"agent": "method"})


def aggregate(trips: pd.DataFrame) -> pd.DataFrame:
    """Per method: runs, folds, seeds and median / worst / spread of each metric over its runs."""
    runs = per_run(trips)
    rows = []
    for method, g in runs.groupby("method", sort=False):
        row = {"method": method, "runs": len(g), "folds": g["fold"].nunique(),
               "seeds": int((g["seed"] >= 0).any() and g["seed"].nunique()), "trips": int(g["trips"].sum())}
        for key, _, worst in METRICS:
            v = g[key].astype(float)
            row.update({f"{key}_median": float(v.median()), f"{key}_worst": float(worst(v)),
                        f"{key}_spread": float(v.max() - v.min())})
        rows.append(row)
    return pd.DataFrame(rows)


def markdown(table: pd.DataFrame) -> str:
    head = ("| method | runs (folds x seeds) | held-out trips | % of DP median | worst | spread "
            "| Eq. 10 cost median [g] | worst | spread |")
    lines = [head, "|" + "---|" * 9]
    for r in table.itertuples(index=False):
        runs = f"{r.runs} ({r.folds} x {r.seeds or 1})"
        lines.append(f"| {r.method} | {runs} | {r.trips} | {r.pct_of_dp_median:.2f} | {r.pct_of_dp_worst:.2f} "
                     f"| {r.pct_of_dp_spread:.2f} | {r.cost_total_median:.1f} | {r.cost_total_worst:.1f} "
                     f"| {r.cost_total_spread:.1f} |")
    return "\n".join(lines) + "\n"


def figure(trips: pd.DataFrame, path):
    """Per method the runs' medians (points, one per fold and seed) over a box of them."""
    runs = per_run(trips)
    methods = list(dict.fromkeys(runs["method"]))
    fig, axes = plt.subplots(1, len(METRICS), figsize=(4.5 * len(METRICS), 0.5 * len(methods) + 2.2))
    for ax, (key, label, _) in zip(axes, METRICS, strict=True):
        data = [runs.loc[runs["method"] == m, key].astype(float).to_numpy() for m in methods]
        ax.boxplot(data, orientation="horizontal", widths=0.5)
        for i, d in enumerate(data, start=1):
            ax.plot(d, [i] * len(d), "o", ms=4, alpha=0.7, color="tab:blue")
        ax.set_yticks(range(1, len(methods) + 1), methods if ax is axes[0] else [])
        ax.set_xlabel(f"{label}, median over a fold's held-out trips")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{runs['fold'].nunique()}-fold study: one point per fold and seed", fontsize=9, loc="left")
    return _save(fig, path)
