"""`hev eval CYCLE`: trained policies (greedy), DP and the rule-based baseline on one cycle.

For each method a trajectory (`trajectories/NAME.parquet`), the flat figures of
`hevems_cli.evaluation.scoring` in `summary.json` under `methods`, per-method MLflow metrics
`NAME.KEY`, the seed's figures and `report.md` beside them (docs/eval.md).
"""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd

from hevems_cli import metrics as M
from hevems_cli.configs.eval import EvalConfig
from hevems_cli.controllers.rule import rule_policy
from hevems_cli.cycles import load_cycle
from hevems_cli.errors import HevError
from hevems_cli.evaluation import figures as F
from hevems_cli.evaluation import sources as S
from hevems_cli.evaluation.report import text_table, write_report
from hevems_cli.evaluation.scoring import SocCorrection, TimedPolicy, add_pct_of_dp, curve_points, score
from hevems_cli.io import write_parquet_atomic
from hevems_cli.model.api import prepare_steps, rollout
from hevems_cli.model.build import build_powertrain, model_hash
from hevems_cli.tracking import StageRun, tracking_uri


def _read_client(cfg: EvalConfig, run: StageRun):
    """A client on the store the train runs live in (even with this run's tracking disabled)."""
    if run.active:
        return run.client
    uri = tracking_uri(cfg.tracking.uri)
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).exists():
        return None
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


def _policy_callable(policy, steps):
    def decide(k: int, soc: float) -> float:
        return policy.engine_power_w(steps, k, soc)

    return decide


def run(cfg: EvalConfig, out_dir: Path, run: StageRun) -> dict:
    from hevems_cli.dp import fuel_vs_final_soc, solve_cached

    t_start = time.perf_counter()
    ecfg, p = cfg.eval, cfg.problem
    cycle = load_cycle(cfg.cycle)
    pt = build_powertrain(cfg.vehicle)
    steps = prepare_steps(pt, cycle, p.trace_miss)
    mhash = model_hash(cfg.vehicle)
    run.input_hash("cycle", cycle.content_hash())
    run.input_hash("model", mhash)

    client = _read_client(cfg, run)
    sources = S.resolve_sources(list(ecfg.runs), client, f"{cfg.tracking.experiment_prefix}-train",
                                list(ecfg.agents))
    if not sources:
        print("hev eval: no trained policy found (give eval.runs=[RUN_ID,...] or train one); "
              "evaluating DP and the rule baseline only")

    # ------------------------------------------------------------------ trajectories
    trajs: dict[str, pd.DataFrame] = {}
    timing: dict[str, TimedPolicy] = {}
    t0 = time.perf_counter()
    dp = solve_cached(cfg.vehicle, cycle, p, ecfg.dp, ecfg.dp.cache_dir)
    dp_s = time.perf_counter() - t0
    trajs["dp"] = dp.trajectory
    timing["rule"] = TimedPolicy(rule_policy(ecfg.rule, steps, pt.pe_max_w))
    trajs["rule"] = rollout(pt, steps, timing["rule"], p.soc_initial, p.soc_ref, p.delta)
    for src in sources:
        policy = S.load(src)
        timing[src.name] = TimedPolicy(_policy_callable(policy, steps))
        trajs[src.name] = rollout(pt, steps, timing[src.name], p.soc_initial, p.soc_ref, p.delta)
        print(f"hev eval: {src.name} <- {src.ref}")

    # ------------------------------------------------------------------ SoC correction
    finals = [float(df["soc_next"].iloc[-1]) for df in trajs.values()]
    targets = curve_points(p.soc_initial, finals, ecfg.curve_soc_spacing, ecfg.curve_min_points,
                           ecfg.curve_margin, cfg.vehicle.soc_min, cfg.vehicle.soc_max, ecfg.curve_max_points)
    t0 = time.perf_counter()
    curve = fuel_vs_final_soc(pt, steps, p, ecfg.dp, targets, fuel_density_kgpl=cfg.vehicle.fuel_density_kgpl,
                              progress=False)
    curve_s = time.perf_counter() - t0
    ok = curve[curve["feasible"]] if "feasible" in curve.columns else curve.dropna()
    if len(ok) < 2:
        raise HevError(f"cycle '{cycle.name}': DP reaches fewer than two of the final SoCs "
                       f"{', '.join(f'{x:.3f}' for x in targets)}; cannot SoC-correct")
    corr = SocCorrection(p.soc_initial, ok["soc_final"].to_numpy(float), ok["fuel_g"].to_numpy(float),
                         M.vehicle_g_per_soc(cfg.vehicle, ecfg.correction_eta))
    curve_path = write_parquet_atomic(curve, out_dir / "dp_fuel_vs_final_soc.parquet",
                                      {"cycle": cycle.name, "model_hash": mhash})

    # ------------------------------------------------------------------ figures per method
    methods: dict[str, dict] = {}
    rho = cfg.vehicle.fuel_density_kgpl
    methods["dp"] = score(dp.trajectory, steps.distance_m, rho, corr, kind="dp")
    methods["dp"]["solve_s"] = dp_s
    methods["rule"] = score(trajs["rule"], steps.distance_m, rho, corr, kind="rule",
                            decision_us=timing["rule"].mean_us(), decision_us_p99=timing["rule"].p99_us())
    for src in sources:
        m = score(trajs[src.name], steps.distance_m, rho, corr, kind="policy",
                  decision_us=timing[src.name].mean_us(), decision_us_p99=timing[src.name].p99_us(),
                  train_wall_s=src.train_wall_s, episodes=src.episodes)
        m.update({"agent": src.agent, "train_run_id": src.run_id, "train_cycle": src.train_cycle,
                  "policy": src.ref})
        m.update({("train_" + k if k == "gap_to_dp_pct" else k): v for k, v in src.info.items()})
        methods[src.name] = m
    add_pct_of_dp(methods)

    # ------------------------------------------------------------------ outputs
    traj_dir = out_dir / "trajectories"
    for name, df in trajs.items():
        meta = {"cycle": cycle.name, "method": name, "model_hash": mhash, "cycle_hash": cycle.content_hash(),
                "soc_initial": p.soc_initial}
        src = next((s for s in sources if s.name == name), None)
        if src is not None:
            meta.update({"policy": src.ref, "train_run_id": src.run_id or ""})
        write_parquet_atomic(df, traj_dir / f"{name}.parquet", meta)
    figs: list[Path] = []
    if ecfg.plots:
        figs.append(F.soc_figure(trajs, out_dir / "soc.png", cycle.name))
        for name in [s.name for s in sources] or ["rule"]:
            figs.append(F.power_split_figure(name, trajs[name], dp.trajectory, out_dir / f"power_split_{name}.png",
                                             cycle.name, list(trajs)))
        curves = {s.name: s.reward_curve for s in sources if s.reward_curve is not None}
        # colours() gives dp and rule fixed colours, so each agent keeps its colour across figures
        if sources:
            figs.append(F.reward_figure(curves, out_dir / "rewards.png"))
        figs.append(F.operating_points_figure(pt, trajs, out_dir / "operating_points.png", cycle.name))
        figs.append(F.correction_figure(corr, methods, out_dir / "correction.png", cycle.name))

    dp_residual = corr.fuel_at(methods["dp"]["soc_final"]) - methods["dp"]["fuel_g"]
    summary = {
        "cycle": cycle.name,
        "steps": steps.n,
        "distance_km": steps.distance_m / 1000.0,
        "trace_misses": steps.trace_misses,
        "soc_initial": p.soc_initial,
        "methods": methods,
        "correction": {
            "dp_g_per_soc": corr.dp_g_per_soc(),
            "equiv_g_per_soc": corr.equiv_g_per_soc,
            "eta": ecfg.correction_eta,
            "curve_soc": [float(x) for x in corr.curve_soc],
            "curve_fuel_g": [float(x) for x in corr.curve_fuel_g],
            "dp_curve_residual_g": dp_residual,
        },
        "dp_g_per_soc": corr.dp_g_per_soc(),
        "equiv_g_per_soc": corr.equiv_g_per_soc,
        "dp_solve_s": dp_s,
        "curve_s": curve_s,
        "figures": [f.name for f in figs],
        "report": "report.md",
        "mlflow_run_id": run.run_id,
    }
    report = write_report(summary, out_dir)

    # ------------------------------------------------------------------ tracking
    for name, m in methods.items():
        run.log_metrics({f"{name}.{k}": v for k, v in m.items()})
        src = next((s for s in sources if s.name == name), None)
        if src is not None:
            run.link_upstream(f"train.{name}", src.run_id)
    run.set_tags({"hev.eval.cycle": cycle.name, "hev.eval.methods": ",".join(methods)})
    run.log_artifacts(traj_dir, "trajectories")
    run.log_artifact(curve_path)
    for f in figs:
        run.log_artifact(f, "report")
    run.log_artifact(report, "report")

    summary["wall_s"] = time.perf_counter() - t_start
    print(text_table(summary))
    print(f"hev eval: report {report}")
    return summary
