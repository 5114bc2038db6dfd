"""`hev dp`: the DP optimum on one cycle: trajectory, summary, plots, the fuel-final-SoC curve."""

from __future__ import annotations

import time
from pathlib import Path

from hevems_cli.configs.dp import DPConfig
from hevems_cli.cycles import load_cycle
from hevems_cli.dp import fuel_vs_final_soc, solve, solve_cached, tradeoff_slope
from hevems_cli.io import atomic_write, write_parquet_atomic
from hevems_cli.model.api import prepare_steps
from hevems_cli.model.build import build_powertrain, model_hash
from hevems_cli.numba_start import skip_blas_probe
from hevems_cli.tracking import StageRun

# Figures: matplotlib costs 0.45 s to import (python -X importtime) in a ~1.5 s `hev dp`, so the
# plotting modules are imported where a figure is drawn in this process, and a background-tracked
# run (JournalRun) leaves soc.png / power_split.png to its recorder instead.
PENDING_NOTE = "drawn by the tracking recorder after the command returns (tracking.wait_recorded)"


def _figures(run: StageRun, res, trajectory_path: Path, out_dir: Path, name: str) -> list[str]:
    """soc.png and power_split.png of the DP trajectory, logged under plots/; returns the names of
    those left to the recorder."""
    figures = [("soc", out_dir / "soc.png", f"DP SoC on {name}"),
               ("power_split", out_dir / "power_split.png", f"DP power split on {name}")]
    if run.defers_figures:
        for plot, png, title in figures:
            run.defer_figure(plot, trajectory_path, png, title, "DP", "plots")
        return [png.name for _, png, _ in figures]
    from hevems_cli.plots import FIGURES  # matplotlib: see above

    for plot, png, title in figures:
        run.log_artifact(FIGURES[plot]({"DP": res.trajectory}, png, title), "plots")
    return []


def _tradeoff(cfg: DPConfig, pt, steps, out_dir: Path, run: StageRun, name: str) -> dict:
    targets = [cfg.problem.soc_initial + off for off in cfg.dp.tradeoff_offsets]
    df = fuel_vs_final_soc(pt, steps, cfg.problem, cfg.dp, targets,
                           fuel_density_kgpl=cfg.vehicle.fuel_density_kgpl)
    slope = tradeoff_slope(df, cfg.problem.soc_initial)
    csv = atomic_write(out_dir / "tradeoff.csv", lambda tmp: df.to_csv(tmp, index=False))
    run.log_artifact(csv)
    if cfg.dp.plots:
        from hevems_cli.dp.plots import plot_tradeoff  # matplotlib: see above (dp.tradeoff is off by default)

        run.log_artifact(plot_tradeoff(df, slope, out_dir / "tradeoff.png", f"DP fuel vs final SoC on {name}"),
                         "plots")
    print(f"{name}: fuel vs final SoC slope {slope:.1f} g per unit SoC "
          f"({int(df['feasible'].sum())} of {len(df)} targets reachable)")
    return {"tradeoff_slope_g_per_soc": slope, "tradeoff_points": int(df["feasible"].sum())}


def run(cfg: DPConfig, out_dir: Path, run: StageRun) -> dict:
    t0 = time.perf_counter()
    skip_blas_probe()  # ~0.2 s of CPU: numba's start-up imports scipy.linalg for nothing (hevems_cli/numba_start.py)
    cycle = load_cycle(cfg.cycle)
    pt = build_powertrain(cfg.vehicle)
    steps = prepare_steps(pt, cycle, cfg.problem.trace_miss)  # InfeasibleCycleError: the SPEC message
    if cfg.dp.cache:
        res = solve_cached(cfg.vehicle, cycle, cfg.problem, cfg.dp)
    else:
        res = solve(pt, steps, cfg.problem, cfg.dp, fuel_density_kgpl=cfg.vehicle.fuel_density_kgpl)
    meta = {"cycle": cycle.name, "controller": "dp", "vehicle": cfg.vehicle.name,
            "model_hash": model_hash(cfg.vehicle), "cycle_hash": cycle.content_hash(),
            "terminal": res.terminal, "soc_points": res.soc_points, "action_points": res.action_points,
            "dp_cache_key": res.cache_key or ""}
    path = write_parquet_atomic(res.columns, out_dir / "trajectory.parquet", meta)  # no pandas: DPResult
    run.input_hash("cycle", meta["cycle_hash"])
    run.input_hash("model", meta["model_hash"])
    run.set_tags({"dp.cache_key": res.cache_key or "", "dp.cache_hit": res.cache_hit})
    run.log_artifact(path)
    pending = _figures(run, res, path, out_dir, cycle.name) if cfg.dp.plots else []
    summary = {"cycle": cycle.name, "vehicle": cfg.vehicle.name, **res.summary()}
    if pending:
        summary["figures_pending"] = f"{', '.join(pending)}: {PENDING_NOTE}"
    if res.forward_fallbacks:
        print(f"{cycle.name}: warning: {res.forward_fallbacks} forward step(s) found no finite cost-to-go "
              "at the actual SoC (see docs/dp.md); refine dp.soc_step")
    if cfg.dp.tradeoff:
        summary.update(_tradeoff(cfg, pt, steps, out_dir, run, cycle.name))
    summary["wall_s"] = time.perf_counter() - t0
    f = res.figures
    print(f"{cycle.name}: DP {f['fuel_g']:.1f} g, {f['fuel_l_per_100km']:.3f} L/100 km, {f['mpg']:.1f} mpg, "
          f"SoC {cfg.problem.soc_initial:.3f} -> {f['soc_final']:.4f}, kernel {res.kernel_s:.3f} s"
          f"{' (cached)' if res.cache_hit else ''}, grid {res.steps} x {res.soc_points} x {res.action_points}")
    return summary
