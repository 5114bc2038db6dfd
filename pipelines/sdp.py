"""`hev sdp`: the driver model from a list of trips, the shortest-path SDP on it, and its causal
controller run on `cycle` beside DP with the same key-off cost (docs/sdp.md)."""

from __future__ import annotations

import time
from pathlib import Path

from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.configs.sdp import SDPConfig
from hevems_cli.cycles import load_cycle
from hevems_cli.dp.solver import Solver
from hevems_cli.io import write_parquet_atomic
from hevems_cli.model.api import prepare_steps
from hevems_cli.model.build import build_powertrain, model_hash
from hevems_cli.numba_start import skip_blas_probe
from hevems_cli.sdp import driver_model as dm
from hevems_cli.sdp.cache import configured_solution, training_trips
from hevems_cli.sdp.controller import run as run_controller
from hevems_cli.tracking import StageRun


def _compare(cfg: SDPConfig, pt, res, model, out_dir: Path, run: StageRun) -> dict:
    cycle = load_cycle(cfg.cycle)
    steps = prepare_steps(pt, cycle, cfg.problem.trace_miss)
    sdp = run_controller(pt, steps, res, model.grid, cfg.problem.soc_initial, str(cfg.sdp.policy),
                         cfg.vehicle.fuel_density_kgpl)
    meta = {"cycle": cycle.name, "controller": "sdp", "vehicle": cfg.vehicle.name,
            "model_hash": model_hash(cfg.vehicle), "cycle_hash": cycle.content_hash()}
    run.log_artifact(write_parquet_atomic(sdp.columns, out_dir / "trajectory.parquet", meta))
    dp = Solver(pt, steps, cfg.problem, DPGridConfig(progress=False)).solve(res.keyoff)
    f = sdp.figures
    print(f"{cycle.name}: SDP ({sdp.mode}) {f['fuel_g']:.1f} g, {f['fuel_l_per_100km']:.3f} L/100 km, SoC "
          f"{cfg.problem.soc_initial:.3f} -> {f['soc_final']:.4f}, cost {sdp.cost_total:.2f} g; DP with the same "
          f"key-off cost {dp.cost_total:.2f} g ({100 * dp.cost_total / sdp.cost_total:.1f} % of SDP's)")
    return {"cycle": cycle.name, **{f"sdp_{k}": v for k, v in f.items()}, "sdp_cost_total": sdp.cost_total,
            "sdp_fallbacks": sdp.fallbacks, "dp_cost_total": dp.cost_total, "dp_fuel_g": dp.figures["fuel_g"],
            "dp_soc_final": dp.figures["soc_final"]}


def run(cfg: SDPConfig, out_dir: Path, run: StageRun) -> dict:
    t0 = time.perf_counter()
    skip_blas_probe()
    trips = training_trips(cfg.driver)
    pt = build_powertrain(cfg.vehicle)
    model, res, hit, key = configured_solution(cfg.vehicle, cfg.problem, cfg.driver, cfg.sdp)
    dm.save(model, out_dir)
    run.log_artifact(out_dir / dm.ARTEFACT_JSON)
    run.log_artifact(out_dir / dm.ARTEFACT_NPZ)
    if cfg.sdp.plots:
        from hevems_cli.sdp.plots import plot_transitions  # matplotlib only where a figure is drawn

        run.log_artifact(plot_transitions(model, out_dir / "transitions.png"), "plots")
    import numpy as np

    np.savez(out_dir / "policy.npz", J=res.J, EJ=res.EJ, policy_w=res.policy_w, p_end=res.p_end,
             soc=res.grid.soc, pe_w=res.grid.pe_w)
    run.log_artifact(out_dir / "policy.npz")
    run.set_tags({"sdp.cache_key": key, "sdp.cache_hit": hit})
    print(f"SDP: {model.summary()['states_visited']} of {model.n} driving states visited in {len(trips)} trips; "
          f"{res.iterations} sweeps, residual {res.residual_g:.2e} g, bound {res.error_bound_g:.3f} g, "
          f"kernel {res.kernel_s:.2f} s{' (cached)' if hit else ''}")
    summary = {"trips": len(trips), **model.summary(), **res.summary(), "cache_hit": hit, "cache_key": key}
    summary.update(_compare(cfg, pt, res, model, out_dir, run))
    summary["wall_s"] = time.perf_counter() - t0
    return summary
