"""`hev experiment fleet [--catalog DIR] [--out DIR] [--max-trips N | --trips ID,...] [KEY=VALUE ...]`:
every method of `hev eval` (dp, rule, ecms, sdp and the deployed policies) on every trip of a catalog
(the shipped data/catalog by default), one table and one figure (issue 28 item 4, docs/eval.md "Fleet").

The policies are resolved once (`eval.runs=[...]` as given, else the latest FINISHED train run of
each agent in the store, as `hev eval` does) and every trip is evaluated with the same list: one
`hev eval -m cycle=catalog cycle.trip_id=ID1,ID2,...` sweep (the reproduce plan's `Step`, so a
finished trip, same arguments, is skipped when the command runs again; DP and its fuel-final-SoC
curve are cached per trip under `eval.dp.cache_dir`). With a process launcher the first trip runs
alone first (it solves sdp's cached driver-model SDP, which every later trip reads). A progress
line per finished trip with the ETA (weighted by the trips' steps). Then
`hevems_cli.evaluation.fleet` aggregates the trips' summary.json into OUT/fleet.json, OUT/fleet.md
(the summary row per method, the trips where a learned policy loses to the rule or to A-ECMS, the
cost) and OUT/fleet.png. A trip whose eval fails (e.g. a trace the powertrain cannot follow:
`problem.trace_miss=true` clips it) is listed, not fatal. Everything printed also goes to OUT/fleet.log.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import threading
import time
from pathlib import Path

from hevems_cli.errors import HevError
from hevems_cli.reproduce import plan as rplan
from hevems_cli.tracking.sweep import JOB_STATUS
from hevems_pipelines.reproduce import Log, StepFailed, run_step

POLL_S = 5.0


def _parse(argv):
    ap = argparse.ArgumentParser(prog="hev experiment fleet", description=__doc__.split("\n\n")[0])
    ap.add_argument("--catalog", default="data/catalog", help="catalog folder (`hev ingest output=DIR`)")
    ap.add_argument("--out", default="outputs/fleet", help="output folder (the sweep's jobs in OUT/trips/)")
    ap.add_argument("--max-trips", type=int, default=0, help="N trips spread evenly over the catalog (0: all)")
    ap.add_argument("--trips", default="", help="these trip ids only (comma list)")
    ap.add_argument("--launcher", default="joblib", help="hydra/launcher of the sweep (basic: one trip at a time)")
    ap.add_argument("--plan-only", action="store_true", help="print the trips and policies, run nothing")
    ap.add_argument("overrides", nargs="*", help="`hev eval` keys, KEY=VALUE (eval.runs=[...], eval.dp.*, ...)")
    return ap.parse_args(argv)


def select_trips(catalog, max_trips: int = 0, only: str = "") -> list[dict]:
    """The catalog's trips (id, steps, vehicle) sorted by id; `only` (comma list) or `max_trips`
    evenly spaced ones (every vehicle and length, not the first N of one vehicle)."""
    from hevems_cli.catalog import read_catalog

    cat = read_catalog(catalog).sort_values("trip_id")
    rows = [{"trip_id": str(r.trip_id), "steps": int(round(float(r.duration_s))), "vehicle_id": str(r.vehicle_id)}
            for r in cat.itertuples(index=False)]
    if only:
        want = [t.strip() for t in only.split(",") if t.strip()]
        by_id = {r["trip_id"]: r for r in rows}
        missing = [t for t in want if t not in by_id]
        if missing:
            raise HevError(f"--trips: {', '.join(missing)} not in {catalog}")
        return [by_id[t] for t in want]
    if max_trips and max_trips < len(rows):
        step = len(rows) / max_trips
        rows = [rows[int(i * step)] for i in range(max_trips)]
    return rows


def _policies(overrides: list[str], first_trip: str, catalog: str) -> tuple[list[str], list[str]]:
    """(the overrides with `eval.runs=[...]` resolved once, the policy refs); a config error exits 2."""
    from hevems_cli.configs import register_configs
    from hevems_cli.evaluation import sources as eval_sources
    from hevems_cli.tracking import client, tracking_uri
    from hevems_pipelines.runner import validate_overrides

    register_configs()
    cfg = validate_overrides("eval", ["cycle=catalog", f"cycle.trip_id={first_trip}", f"cycle.catalog_dir={catalog}",
                                      *overrides])
    if any(o.startswith("eval.runs=") for o in overrides):
        return overrides, list(cfg.eval.runs)
    uri = tracking_uri(cfg.tracking.uri)
    store = None if uri.startswith("sqlite:///") and not Path(uri[len("sqlite:///"):]).exists() else client(uri)
    srcs = eval_sources.resolve_sources([], store, f"{cfg.tracking.experiment_prefix}-train", list(cfg.eval.agents))
    refs = [s.ref for s in srcs]
    return ([*overrides, f"eval.runs=[{','.join(refs)}]"] if refs else overrides), refs


def build_step(trips: list[dict], catalog: str, overrides: list[str], out: Path, launcher: str) -> rplan.Step:
    from hevems_cli.evaluation.baselines import BASELINES

    axis = rplan.Axis("cycle.trip_id", tuple(t["trip_id"] for t in trips), "", "${cycle.trip_id}")
    step = rplan.Step("fleet", "eval", ["cycle=catalog", f"cycle.catalog_dir={catalog}", "eval.plots=false",
                                        *overrides, f"hydra/launcher={launcher}"],
                      [axis], out / "trips", "fleet", salt={"methods": list(BASELINES)})
    step.build_jobs()
    rplan.assign_hashes([step])
    return step


def _status(job) -> str | None:
    """FINISHED / FAILED when the job's sweep process recorded it, else None."""
    if (job.dir / "summary.json").exists():
        return "FINISHED"
    try:
        return json.loads((job.dir / JOB_STATUS).read_text()).get("status")
    except (OSError, ValueError):
        return None


def _progress(jobs, steps_of: dict[str, int], log, stop: threading.Event) -> None:
    """One line per finished trip: done/total, failed, elapsed, ETA from the steps done so far."""
    t0, seen = time.perf_counter(), set()
    total = sum(steps_of[j.name] for j in jobs) or 1
    while not stop.wait(POLL_S):
        new = [j for j in jobs if j.name not in seen and _status(j) in ("FINISHED", "FAILED")]
        if not new:
            continue
        seen |= {j.name for j in new}
        done = sum(steps_of[n] for n in seen)
        el = time.perf_counter() - t0
        failed = sum(_status(j) == "FAILED" for j in jobs if j.name in seen)
        eta = el * (total - done) / done if done else 0.0
        log(f"  fleet: {len(seen)}/{len(jobs)} trips ({failed} failed), {rplan.fmt_s(el)} elapsed, "
            f"ETA {rplan.fmt_s(eta)} (last: {new[-1].name})")


def run_sweep(step: rplan.Step, trips: list[dict], out: Path, log, launcher: str) -> float:
    """The pending trips (the first alone first under a process launcher); wall seconds."""
    todo = rplan.pending(step)
    log(f"fleet: {len(todo)} of {len(step.jobs)} trips to evaluate ({len(step.jobs) - len(todo)} done before)")
    if not todo:
        return 0.0
    for j in todo:  # a failed try's status must not count as this run's
        (j.dir / JOB_STATUS).unlink(missing_ok=True)
    env = {**os.environ, "HEV_NO_PROGRESS": "1"}
    stop = threading.Event()
    steps_of = {t["trip_id"]: t["steps"] for t in trips}
    threading.Thread(target=_progress, args=(todo, steps_of, log, stop), daemon=True).start()
    groups = [todo[:1], todo[1:]] if launcher != "basic" and len(todo) > 1 else [todo]
    t0 = time.perf_counter()
    try:
        for g in groups:
            try:
                run_step(dataclasses.replace(step, jobs=g), out, env, log, progress=False)
            except StepFailed as exc:
                log(f"fleet: {exc}")
    finally:
        time.sleep(POLL_S + 0.5)  # the last progress line
        stop.set()
    return time.perf_counter() - t0


def collect(step: rplan.Step, trips: list[dict]) -> tuple[dict, dict, dict, float | None]:
    """(trip -> method rows, trip -> its cost figures, trip -> why it failed, SoC_0)."""
    from hevems_cli.catalog import named_trips
    from hevems_cli.evaluation import fleet as fl

    aliases = {k: str(v["trip_id"]) for k, v in named_trips().items()}
    steps_of = {t["trip_id"]: t["steps"] for t in trips}
    per_trip, costs, failed, soc0 = {}, {}, {}, None
    for j in step.jobs:
        trip = j.values["cycle.trip_id"]
        try:
            summ = json.loads((j.dir / "summary.json").read_text())
        except (OSError, ValueError):
            try:
                failed[trip] = json.loads((j.dir / JOB_STATUS).read_text()).get("error") or "no summary.json"
            except (OSError, ValueError):
                failed[trip] = "not run (no summary.json)"
            continue
        per_trip[trip] = fl.trip_rows(trip, summ, aliases)
        soc0 = summ.get("soc_initial", soc0)
        costs[trip] = {"steps": summ.get("steps", steps_of.get(trip, 0)), "wall_s": summ.get("wall_s"),
                       "dp_solve_s": summ.get("dp_solve_s"), "curve_s": summ.get("curve_s"),
                       "method_s": fl.decision_seconds(summ)}
    return per_trip, costs, failed, soc0


def write_outputs(step, trips, catalog_rows, out: Path, command: str, wall_s: float, log) -> dict:
    from hevems_cli.evaluation import fleet as fl
    from hevems_cli.evaluation.fleet_figure import fleet_figure
    from hevems_cli.io import atomic_write, write_json_atomic
    from hevems_cli.reproduce.collect import COST_BOUND, SOC_TOL

    per_trip, costs, failed, soc0 = collect(step, trips)
    loss_rows = fl.losses(per_trip)
    doc = {"command": command, "catalog": step.args[1].split("=", 1)[1], "catalog_trips": len(catalog_rows),
           "wall_s": wall_s, "soc_tol": SOC_TOL, "cost_bound": COST_BOUND, "soc_initial": soc0,
           "table": fl.fleet_table(per_trip), "losses": loss_rows, "loss_counts": fl.loss_counts(per_trip, loss_rows),
           "failed": failed, "cost": fl.cost(costs, sum(t["steps"] for t in catalog_rows), len(catalog_rows)),
           "trip_costs": costs, "per_trip": per_trip}
    write_json_atomic(out / "fleet.json", doc)
    md = fl.fleet_markdown(doc)
    atomic_write(out / "fleet.md", lambda p: p.write_text(md))
    if per_trip:
        fleet_figure(per_trip, out / "fleet.png", float(soc0), SOC_TOL)
    log(md.split("\n## Cost")[0])
    log(f"fleet: wrote {out / 'fleet.md'}, {out / 'fleet.json'}" + (f", {out / 'fleet.png'}" if per_trip else ""))
    return doc


def _run(a, command: str, log) -> int:
    out = Path(a.out)
    try:
        from hevems_cli.paths import resolve_input

        catalog = str(resolve_input(a.catalog))
        catalog_rows = select_trips(catalog)
        trips = select_trips(catalog, a.max_trips, a.trips)
        if not trips:
            raise HevError(f"--catalog: {a.catalog}: no trips")
        overrides, refs = _policies(list(a.overrides), trips[0]["trip_id"], catalog)
    except HevError as exc:
        print(f"hev experiment fleet: error: {exc}", file=sys.stderr)
        return 2
    step = build_step(trips, catalog, overrides, out, a.launcher)
    log(f"{command} ({time.strftime('%Y-%m-%d %H:%M:%S %Z')}): {len(trips)} of {len(catalog_rows)} trips of "
        f"{catalog}, {sum(t['steps'] for t in trips)} steps; policies: {', '.join(refs) or 'none (baselines only)'}")
    if a.plan_only:
        return 0
    wall = run_sweep(step, trips, out, log, a.launcher)
    doc = write_outputs(step, trips, catalog_rows, out, command, wall, log)
    return 1 if doc["failed"] and not doc["per_trip"] else 0


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    a = _parse(argv)
    log = Log(Path(a.out) / "fleet.log")
    try:
        return _run(a, " ".join(["hev experiment fleet", *argv]), log)
    finally:
        log.close()


if __name__ == "__main__":
    raise SystemExit(main())
