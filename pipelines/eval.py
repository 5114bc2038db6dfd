"""`hev eval CYCLE`: trained policies (greedy), DP and the other baselines on one cycle.

For each method a trajectory (`trajectories/NAME.parquet`), the flat figures of
`hevems_cli.evaluation.scoring` in `summary.json` under `methods`, per-method MLflow metrics
`NAME.KEY`, the seed's figures and `report.md` beside them (docs/eval.md). The baselines run beside
the policies are the registry `hevems_cli.evaluation.baselines.BASELINES` (DP, the rule).
"""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd

from hevems_cli.configs.eval import EvalConfig
from hevems_cli.cycles import load_cycle
from hevems_cli.dp import solve_cached
from hevems_cli.dp.soc_correction import DPReference, FuelSocCurve, fuel_soc_table, vehicle_g_per_soc
from hevems_cli.errors import HevError
from hevems_cli.evaluation import figures as eval_figures
from hevems_cli.evaluation import sources as eval_sources
from hevems_cli.evaluation.baselines import BASELINES, EvalCase, MethodRun, closed_loop
from hevems_cli.evaluation.report import text_table, write_report
from hevems_cli.evaluation.scoring import add_pct_of_dp, curve_points, score
from hevems_cli.io import write_parquet_atomic
from hevems_cli.model.api import prepare_steps
from hevems_cli.model.build import build_powertrain, model_hash
from hevems_cli.tracking import StageRun, client, tracking_uri


def _read_client(cfg: EvalConfig, run: StageRun):
    """A client on the store the train runs live in (even with this run's tracking disabled, or
    tracked by a `JournalRun`, which has no client: `tracking.mode=background`); None when that
    store does not exist (a SQLite file never created: nothing to read)."""
    if run.client is not None:
        return run.client
    uri = tracking_uri(cfg.tracking.uri)
    if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).exists():
        return None
    return client(uri)


def _case(cfg: EvalConfig, run: StageRun) -> EvalCase:
    """The cycle, the powertrain and DP's solution on it (the yardstick)."""
    p = cfg.problem
    cycle = load_cycle(cfg.cycle)
    pt = build_powertrain(cfg.vehicle)
    steps = prepare_steps(pt, cycle, p.trace_miss)
    run.input_hash("cycle", cycle.content_hash())
    run.input_hash("model", model_hash(cfg.vehicle))
    t0 = time.perf_counter()
    dp = solve_cached(cfg.vehicle, cycle, p, cfg.eval.dp, cfg.eval.dp.cache_dir)
    return EvalCase(cfg, pt, cycle, steps, dp, time.perf_counter() - t0)


def _sources(cfg: EvalConfig, run: StageRun) -> list[eval_sources.PolicySource]:
    ecfg = cfg.eval
    sources = eval_sources.resolve_sources(list(ecfg.runs), _read_client(cfg, run), f"{cfg.tracking.experiment_prefix}-train",
                                list(ecfg.agents))
    if not sources:
        print("hev eval: no trained policy found (give eval.runs=[RUN_ID,...] or train one); "
              "evaluating the baselines only")
    return sources


def _run_methods(case: EvalCase, sources: list[eval_sources.PolicySource]) -> dict[str, MethodRun]:
    """Every baseline of the registry, then every policy, driven over the cycle."""
    runs = {name: b.run(case) for name, b in BASELINES.items()}
    for src in sources:
        runs[src.name] = closed_loop(case, eval_sources.load(src).controller(case.steps, case.pt))
        print(f"hev eval: {src.name} <- {src.ref}")
    return runs


def _reference(case: EvalCase, runs: dict[str, MethodRun]) -> tuple[DPReference, pd.DataFrame, float]:
    """DP's reference with its fuel-final-SoC curve over every method's final SoC (and the time
    the curve took)."""
    cfg, p, ecfg = case.cfg, case.cfg.problem, case.cfg.eval
    finals = [float(r.trajectory["soc_next"].iloc[-1]) for r in runs.values()]
    targets = curve_points(p.soc_initial, finals, ecfg.curve_soc_spacing, ecfg.curve_min_points,
                           ecfg.curve_margin, cfg.vehicle.soc_min, cfg.vehicle.soc_max, ecfg.curve_max_points)
    t0 = time.perf_counter()
    table = fuel_soc_table(case.pt, case.steps, cfg.vehicle, case.cycle, p, ecfg.dp, targets)
    curve_s = time.perf_counter() - t0
    try:
        curve = FuelSocCurve.from_table(table)
    except HevError as exc:
        raise HevError(f"cycle '{case.cycle.name}': DP reaches fewer than two of the final SoCs "
                       f"{', '.join(f'{x:.3f}' for x in targets)}; cannot SoC-correct") from exc
    ref = DPReference.from_dp(case.cycle.name, case.dp, p.soc_initial,
                              vehicle_g_per_soc(cfg.vehicle, ecfg.correction_eta), curve)
    return ref, table, curve_s


def _score_methods(case: EvalCase, ref: DPReference, runs: dict[str, MethodRun],
                   sources: list[eval_sources.PolicySource]) -> dict[str, dict]:
    by_name = {s.name: s for s in sources}
    rho, dist = case.cfg.vehicle.fuel_density_kgpl, case.steps.distance_m
    methods: dict[str, dict] = {}
    for name, r in runs.items():
        src = by_name.get(name)
        timing = {} if r.timing is None else {"decision_us": r.timing.mean_us(),
                                              "decision_us_p99": r.timing.p99_us()}
        train = {} if src is None else {"train_wall_s": src.train_wall_s, "episodes": src.episodes}
        m = score(r.trajectory, dist, rho, ref, kind="policy" if src else name, **timing, **train)
        m.update(r.extra)
        if src is not None:
            m.update({"agent": src.agent, "train_run_id": src.run_id, "train_cycle": src.train_cycle,
                      "policy": src.ref})
            m.update({("train_" + k if k == "gap_to_dp_pct" else k): v for k, v in src.info.items()})
        methods[name] = m
    add_pct_of_dp(methods)
    return methods


def _write_trajectories(case: EvalCase, runs: dict[str, MethodRun], sources: list[eval_sources.PolicySource],
                        out_dir: Path) -> Path:
    traj_dir = out_dir / "trajectories"
    by_name = {s.name: s for s in sources}
    for name, r in runs.items():
        meta = {"cycle": case.cycle.name, "method": name, "model_hash": model_hash(case.cfg.vehicle),
                "cycle_hash": case.cycle.content_hash(), "soc_initial": case.cfg.problem.soc_initial}
        src = by_name.get(name)
        if src is not None:
            meta.update({"policy": src.ref, "train_run_id": src.run_id or ""})
        write_parquet_atomic(r.trajectory, traj_dir / f"{name}.parquet", meta)
    return traj_dir


def _figures(case: EvalCase, ref: DPReference, runs: dict[str, MethodRun], methods: dict[str, dict],
             sources: list[eval_sources.PolicySource], out_dir: Path) -> list[Path]:
    name = case.cycle.name
    trajs = {n: r.trajectory for n, r in runs.items()}
    figs = [eval_figures.soc_figure(trajs, out_dir / "soc.png", name)]
    # power split of each policy against DP; of the other baselines when there is no policy
    split = [s.name for s in sources] or [n for n in BASELINES if n != "dp"]
    for n in split:
        figs.append(eval_figures.power_split_figure(n, trajs[n], case.dp.trajectory, out_dir / f"power_split_{n}.png",
                                         name, list(trajs)))
    if sources:
        curves = {s.name: s.reward_curve for s in sources if s.reward_curve is not None}
        figs.append(eval_figures.reward_figure(curves, out_dir / "rewards.png"))
    figs.append(eval_figures.operating_points_figure(case.pt, trajs, out_dir / "operating_points.png", name))
    figs.append(eval_figures.correction_figure(ref, methods, out_dir / "correction.png", name))
    return figs


def _summary(case: EvalCase, ref: DPReference, methods: dict[str, dict], figs: list[Path], curve_s: float,
             run: StageRun) -> dict:
    dp = methods["dp"]
    correction = {
        "dp_g_per_soc": ref.g_per_soc_dp(),
        "equiv_g_per_soc": ref.g_per_soc,
        "eta": case.cfg.eval.correction_eta,
        "curve_soc": [float(x) for x in ref.curve.soc_final],
        "curve_fuel_g": [float(x) for x in ref.curve.fuel_g],
        # the curve's interpolation error at DP's own end point
        "dp_curve_residual_g": ref.curve.fuel_at(dp["soc_final"]) - dp["fuel_g"],
    }
    return {
        "cycle": case.cycle.name,
        "steps": case.steps.n,
        "distance_km": case.steps.distance_m / 1000.0,
        "trace_misses": case.steps.trace_misses,
        "soc_initial": case.cfg.problem.soc_initial,
        "methods": methods,
        "correction": correction,
        "dp_g_per_soc": correction["dp_g_per_soc"],
        "equiv_g_per_soc": correction["equiv_g_per_soc"],
        "dp_solve_s": case.dp_solve_s,
        "curve_s": curve_s,
        "figures": [f.name for f in figs],
        "report": "report.md",
        "mlflow_run_id": run.run_id,
    }


def _track(run: StageRun, cycle: str, methods: dict[str, dict], sources: list[eval_sources.PolicySource],
           outputs: list[tuple[Path, str | None]], traj_dir: Path) -> None:
    for name, m in methods.items():
        run.log_metrics({f"{name}.{k}": v for k, v in m.items()})
    for src in sources:
        run.link_upstream(f"train.{src.name}", src.run_id)
    run.set_tags({"hev.eval.cycle": cycle, "hev.eval.methods": ",".join(methods)})
    run.log_artifacts(traj_dir, "trajectories")
    for path, artifact_dir in outputs:
        run.log_artifact(path, artifact_dir)


def run(cfg: EvalConfig, out_dir: Path, run: StageRun, sources: list[eval_sources.PolicySource] | None = None) -> dict:
    if cfg.split is not None:  # every held-out trip of the split's fold (docs/study.md)
        from hevems_pipelines import fold_eval

        return fold_eval.run(cfg, out_dir, run)
    t_start = time.perf_counter()
    case = _case(cfg, run)
    sources = _sources(cfg, run) if sources is None else sources
    runs = _run_methods(case, sources)
    ref, table, curve_s = _reference(case, runs)
    methods = _score_methods(case, ref, runs, sources)

    traj_dir = _write_trajectories(case, runs, sources, out_dir)
    curve_path = write_parquet_atomic(table, out_dir / "dp_fuel_vs_final_soc.parquet",
                                      {"cycle": case.cycle.name, "model_hash": model_hash(cfg.vehicle)})
    figs = _figures(case, ref, runs, methods, sources, out_dir) if cfg.eval.plots else []
    summary = _summary(case, ref, methods, figs, curve_s, run)
    report = write_report(summary, out_dir)
    _track(run, case.cycle.name, methods, sources,
           [(curve_path, None), *((f, "report") for f in figs), (report, "report")], traj_dir)

    summary["wall_s"] = time.perf_counter() - t_start
    print(text_table(summary))
    print(f"hev eval: report {report}")
    return summary
