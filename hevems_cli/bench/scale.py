"""`hev bench scale`: how many jobs a sweep gets through, and what tracking costs.

1. Jobs per minute of a 16-job tiny sweep (`hev simulate -m` over 16 values of `problem.delta`
   on a 209 s cycle, plots off) per launcher: `basic` (one process, jobs in turn, the baseline),
   `joblib` (one process per core), `submitit_local` (one process per job; when installed) and
   `ray` (`hydra/launcher=ray_cluster` with a local Ray of one CPU per core that the launcher
   starts and stops, no dashboard; when the `cluster` extra is installed, else a line says it is
   skipped), on the local SQLite store, and joblib against a tracking server (`hev server`). Each
   sweep is checked: 16 children FINISHED under one FINISHED parent, nothing left RUNNING. From the
   children's run times: the median seconds a job's run took (`job_s`) and the sweep's fixed cost,
   its wall time less the span from the first run's start to the last one's end (`fixed_s`: the
   launcher's start-up, Ray's start and shutdown, the parent run), what BENCHMARKS.md's
   extrapolation to a cluster is made of.
2. Tracking overhead per logged metric: one metric per call (`log_metric`) and 500 per call
   (`log_batch`, what `StageRun.log_metric_series` does) against SQLite and the server.

Each sweep and each overhead measurement runs `repeats` times (`--repeats`, default 3), the
launchers interleaved within a repeat so that a load change hits all of them; a ratio to `basic` is
taken per repeat and reported as median [min, max].

Everything runs in a temporary folder; the server listens on 127.0.0.1 on a free port.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from hevems_cli import server
from hevems_cli.bench.harness import (
    DEFAULT_REPEATS,
    cpu_name,
    machine,
    python,
    save_figures,
    short_cycle_csv,
    spread,
    spread_cell,
)
from hevems_cli.tracking import StageRun, client, running_runs

JOBS = 16
RAY_SKIPPED = "ray: skipped (ray / hydra-ray-launcher not installed: the `cluster` extra, pip install -e '.[cluster]')"
# a local Ray the launcher starts for the sweep: a CPU per core, no dashboard, a 75 MiB object store
RAY_LOCAL = ["hydra/launcher=ray_cluster", "hydra.launcher.ray.init.address=null",
             f"+hydra.launcher.ray.init.num_cpus={os.cpu_count() or 1}", "+hydra.launcher.ray.init.include_dashboard=false",
             "+hydra.launcher.ray.init.object_store_memory=78643200"]


def _launcher_args(launcher: str) -> list[str]:
    if launcher == "ray":
        return RAY_LOCAL
    return [f"hydra/launcher={launcher}", *(["hydra.launcher.n_jobs=-1"] if launcher == "joblib" else [])]


def ray_installed() -> bool:
    return all(importlib.util.find_spec(m) is not None for m in ("ray", "hydra_plugins.hydra_ray_launcher"))


def run_times(children: list) -> tuple[float, float]:
    """(median seconds of a child run, seconds from the first child's start to the last one's end)."""
    spans = [(r.info.start_time / 1e3, r.info.end_time / 1e3) for r in children if r.info.end_time]
    if not spans:
        return float("nan"), float("nan")
    return float(np.median([b - a for a, b in spans])), max(b for _a, b in spans) - min(a for a, _b in spans)


def _sweep(where: Path, launcher: str, uri: str, jobs: int, repeat: int = 0) -> dict:
    """One sweep in a fresh `hev` process: wall time and what the store recorded."""
    store = "server" if uri.startswith("http") else "sqlite"
    tag = f"{launcher}-{store}-r{repeat}"  # an experiment of its own: the checks count this sweep only
    deltas = ",".join(str(100 + 10 * i) for i in range(jobs))
    env = dict(os.environ, MLFLOW_TRACKING_URI=uri, HEV_NO_PROGRESS="1")
    cmd = [sys.executable, "-m", "hevems_cli.cli", "simulate", "-m", *_launcher_args(launcher),
           "cycle=file", f"cycle.path={short_cycle_csv(where)}", "plots=false", f"problem.delta={deltas}",
           f"tracking.experiment_prefix={tag}", f"hydra.sweep.dir={where / tag}"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=where, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{tag} sweep failed: {r.stderr.strip()[-500:]}")
    mc = client(uri)
    runs = mc.search_runs([mc.get_experiment_by_name(f"{tag}-simulate").experiment_id], max_results=1000)
    children = [x for x in runs if "mlflow.parentRunId" in x.data.tags]
    job_s, span_s = run_times(children)
    return {"launcher": launcher, "store": store, "repeat": repeat, "jobs": jobs, "wall_s": wall,
            "job_s": job_s, "fixed_s": wall - span_s,
            "jobs_per_min": jobs / wall * 60.0, "children_finished": sum(x.info.status == "FINISHED" for x in children),
            "runs_recorded": len(runs), "left_running": len(running_runs(mc))}


def _metric_overhead(uri: str, n_single: int, n_batch: int) -> dict:
    """Seconds per metric, one per call and batched, on a fresh run of `uri`."""
    mc = client(uri)
    exp = mc.get_experiment_by_name("bench-overhead")
    exp_id = exp.experiment_id if exp else mc.create_experiment("bench-overhead")
    run_id = mc.create_run(exp_id).info.run_id
    t0 = time.perf_counter()
    for i in range(n_single):
        mc.log_metric(run_id, "single", float(i), step=i)
    single = (time.perf_counter() - t0) / n_single
    sr = StageRun(mc, run_id, "bench-overhead", uri)
    t0 = time.perf_counter()
    sr.log_metric_series("batched", np.arange(n_batch, dtype=float))
    batched = (time.perf_counter() - t0) / n_batch
    mc.set_terminated(run_id)
    return {"store": "server" if uri.startswith("http") else "sqlite", "s_per_metric_single": single,
            "s_per_metric_batched": batched}


def summarise(sweeps: list[dict], overhead: list[dict]) -> tuple[list[dict], list[dict]]:
    """Per launcher and store over the repeats: wall time and jobs/min (median [min, max]), the
    ratio to `basic` of the same repeat, and the worst check; per store the overhead's spread."""
    base = {s["repeat"]: s["jobs_per_min"] for s in sweeps if s["launcher"] == "basic"}
    rows = []
    for key in dict.fromkeys((s["launcher"], s["store"]) for s in sweeps):
        rs = [s for s in sweeps if (s["launcher"], s["store"]) == key]
        rows.append({"launcher": key[0], "store": key[1], "jobs": rs[0]["jobs"], "repeats": len(rs),
                     "wall_s": spread([r["wall_s"] for r in rs]),
                     "jobs_per_min": spread([r["jobs_per_min"] for r in rs]),
                     "x_basic": spread([r["jobs_per_min"] / base[r["repeat"]] for r in rs]),
                     "job_s": spread([r["job_s"] for r in rs]), "fixed_s": spread([r["fixed_s"] for r in rs]),
                     "children_finished_min": min(r["children_finished"] for r in rs),
                     "left_running_max": max(r["left_running"] for r in rs)})
    over = []
    for store in dict.fromkeys(o["store"] for o in overhead):
        os_ = [o for o in overhead if o["store"] == store]
        over.append({"store": store, "repeats": len(os_),
                     "ms_per_metric_single": spread([o["s_per_metric_single"] * 1e3 for o in os_]),
                     "ms_per_metric_batched": spread([o["s_per_metric_batched"] * 1e3 for o in os_])})
    return rows, over


def _print_tables(sweeps: list[dict], overhead: list[dict]) -> None:
    rows, over = summarise(sweeps, overhead)
    print(f"\n{'launcher':<15} {'store':<7} {'jobs':>4} {'wall_s':>7} {'jobs/min':>9} {'x basic':>20} "
          f"{'job_s':>6} {'fixed_s':>7} {'finished':>9} {'RUNNING':>8}")
    for r in rows:
        print(f"{r['launcher']:<15} {r['store']:<7} {r['jobs']:>4} {r['wall_s']['median']:>7.1f} "
              f"{r['jobs_per_min']['median']:>9.1f} {spread_cell(r['x_basic'], '.2f'):>20} "
              f"{r['job_s']['median']:>6.2f} {r['fixed_s']['median']:>7.1f} "
              f"{r['children_finished_min']:>9} {r['left_running_max']:>8}")
    print(f"\n{'store':<7} {'ms/metric, 1 per call':>24} {'ms/metric, batched':>26}")
    for o in over:
        one, bat = o["ms_per_metric_single"], o["ms_per_metric_batched"]
        print(f"{o['store']:<7} {spread_cell(one, '.3f'):>24} {spread_cell(bat, '.4f'):>26}")


def main(json_path: str | None = None, quick: bool = False, repeats: int | None = None) -> dict:
    jobs = 4 if quick else JOBS
    repeats = repeats or (1 if quick else DEFAULT_REPEATS)
    launchers = ["basic", "joblib"]
    if importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is not None:
        launchers.append("submitit_local")
    if ray_installed():
        launchers.append("ray")
    load0 = os.getloadavg()
    command = (f"hev bench scale{' --quick' if quick else ''} --repeats {repeats}"
               + (f" --json {json_path}" if json_path else ""))
    versions = [f"ray {metadata.version('ray')}"] if "ray" in launchers else []
    print(f"machine: {machine(python(), *versions)}")
    print(f"command: {command}   load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")
    if "ray" not in launchers:
        print(RAY_SKIPPED)
    sweeps, overhead = [], []
    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        where = Path(tmp)
        sqlite = f"sqlite:///{where / 'mlflow.db'}"
        proc, url = server.start(server.free_port(), f"sqlite:///{where / 'server.db'}", where / "artifacts",
                                 log_file=where / "server.log")
        try:
            for r in range(repeats):
                sweeps += [_sweep(where, name, sqlite, jobs, r) for name in launchers]
                sweeps.append(_sweep(where, "joblib", url, jobs, r))
                overhead.append(_metric_overhead(sqlite, 50 if quick else 200, 5000))
                overhead.append(_metric_overhead(url, 50 if quick else 200, 5000))
                done = time.perf_counter() - t_start
                eta = done / (r + 1) * (repeats - r - 1)
                print(f"  repeat {r + 1}/{repeats} done ({done:.0f} s, ETA {eta:.0f} s)", file=sys.stderr, flush=True)
        finally:
            server.stop(proc)
    _print_tables(sweeps, overhead)
    load1 = os.getloadavg()
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    print(f"{repeats} repeat(s); wall_s and jobs/min: the median; x basic: the ratio per repeat, median [min, max]; "
          "job_s: a job's run, median; fixed_s: wall less the span of the runs")
    rows, over = summarise(sweeps, overhead)
    figures = {"machine": cpu_name(), "command": command, "quick": quick, "repeats": repeats,
               "load_average_before": load0, "load_average_after": load1, "sweeps": sweeps,
               "tracking_overhead": overhead, "summary": {"sweeps": rows, "tracking_overhead": over}}
    save_figures(json_path, figures)
    return figures


if __name__ == "__main__":  # pragma: no cover
    main(*sys.argv[1:2])
