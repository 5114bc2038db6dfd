"""`hev simulate`: a closed-loop controller (controller=rule | ecms, docs/controllers.md) over one cycle."""

from __future__ import annotations

import time
from pathlib import Path

from hevems_cli.configs.simulate import SimulateConfig
from hevems_cli.controllers.ecms import check_ecms_config, ecms_policy
from hevems_cli.controllers.rule import rule_policy
from hevems_cli.cycles import load_cycle
from hevems_cli.errors import HevError
from hevems_cli.io import write_parquet_atomic
from hevems_cli.model.api import prepare_steps, rollout, trajectory_figures
from hevems_cli.model.build import build_powertrain, model_hash
from hevems_cli.tracking import StageRun


def check_controller(cfg: SimulateConfig) -> None:
    if cfg.controller.name == "ecms":
        check_ecms_config(cfg.ecms)


def controller_policy(cfg: SimulateConfig, pt, steps):
    """(`policy(k, soc) -> P_e`, extra summary fields) of the configured controller."""
    if cfg.controller.name == "ecms":
        policy = ecms_policy(cfg.ecms, pt, steps, cfg.problem)
        return policy, {"lambda0_g_per_soc": policy.lambda0_g_per_soc, "lambda0_source": cfg.ecms.lambda0_source}
    if cfg.controller.name == "sdp":
        from hevems_cli.sdp.controller import configured_policy  # numba kernels: only for this controller

        return configured_policy(cfg, pt, steps)
    return rule_policy(cfg.controller, steps, pt.pe_max_w), {}


def _check_feasible(cfg: SimulateConfig, traj, infeasible: int, path: Path) -> None:
    """A step the controller could not serve (no engine power keeps SoC and the machines in their
    limits) has no fuel figure: the run fails, the trajectory stays for inspection."""
    if not infeasible:
        return
    first = float(traj.loc[~traj["feasible"], "time_s"].iloc[0])
    v = cfg.vehicle
    raise HevError(f"controller '{cfg.controller.name}' left {infeasible} of {len(traj)} steps infeasible "
                   f"(first at t={first:.0f} s; SoC window [{v.soc_min}, {v.soc_max}]): no fuel figure; "
                   f"trajectory in {path}")


def run(cfg: SimulateConfig, out_dir: Path, run: StageRun) -> dict:
    t0 = time.perf_counter()
    check_controller(cfg)
    cycle = load_cycle(cfg.cycle)
    pt = build_powertrain(cfg.vehicle)
    steps = prepare_steps(pt, cycle, cfg.problem.trace_miss)
    policy, controller_info = controller_policy(cfg, pt, steps)
    p = cfg.problem
    traj = rollout(pt, steps, policy, p.soc_initial, p.soc_ref, p.delta)
    figures = trajectory_figures(traj, steps.distance_m, cfg.vehicle.fuel_density_kgpl)
    meta = {"cycle": cycle.name, "controller": cfg.controller.name, "vehicle": cfg.vehicle.name,
            "model_hash": model_hash(cfg.vehicle), "cycle_hash": cycle.content_hash()}
    path = write_parquet_atomic(traj, out_dir / "trajectory.parquet", meta)
    run.input_hash("cycle", cycle.content_hash())
    run.input_hash("model", meta["model_hash"])
    run.log_artifact(path)
    _check_feasible(cfg, traj, figures["infeasible_steps"], path)
    if cfg.plots:
        from hevems_cli.plots import plot_power_split, plot_soc  # matplotlib only where a figure is drawn

        for fig in (plot_soc({cfg.controller.name: traj}, out_dir / "soc.png", f"SoC on {cycle.name}"),
                    plot_power_split({cfg.controller.name: traj}, out_dir / "power_split.png",
                                     f"Power split on {cycle.name}")):
            run.log_artifact(fig, "plots")
    summary = {
        "cycle": cycle.name,
        "controller": cfg.controller.name,
        "steps": steps.n,
        "trace_misses": steps.trace_misses,
        **figures,
        "soc_min": float(min(traj["soc"].min(), traj["soc_next"].min())),
        **controller_info,
        "wall_s": time.perf_counter() - t0,
    }
    print(f"{cycle.name}: {figures['fuel_g']:.1f} g, {figures['fuel_l_per_100km']:.3f} L/100 km, "
          f"{figures['mpg']:.1f} mpg, SoC {p.soc_initial:.3f} -> {figures['soc_final']:.3f}, "
          f"{figures['distance_km']:.2f} km")
    return summary
