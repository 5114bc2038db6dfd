"""`hev eval split=NAME`: every held-out trip of a split's fold, each policy trained on that fold.

The policies are the train runs tagged with the fold's split key (`hev train split=NAME`; the
latest FINISHED run of each agent and seed, `hevems_cli.evaluation.sources.split_sources`); each
trip is `hev eval`'s one-cycle evaluation (DP, the baselines, the policies) written under
`trips/TRIP/` (the sdp method's driver model: the fold's training trips). This job writes `fold_trips.csv` (one row per trip and method) and its summary
(per method the median and worst over the trips); a sweep over the folds ends with the study
report (`hevems_pipelines.study.StudyReport`, docs/study.md).
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from pathlib import Path

import pandas as pd

from hevems_cli.configs.common import CycleConfig, CycleKind
from hevems_cli.configs.eval import EvalConfig
from hevems_cli.evaluation.sources import split_sources
from hevems_cli.io import atomic_write
from hevems_cli.splits import split_trips
from hevems_cli.tracking import StageRun
from hevems_pipelines import eval as eval_stage

FOLD_TRIPS = "fold_trips.csv"
ROW_KEYS = ("pct_of_dp", "cost_total", "fuel_corrected_g", "soc_final", "infeasible_steps")


def _trip_config(cfg: EvalConfig, trip: str, train: tuple[str, ...]) -> EvalConfig:
    """`hev eval`'s config for one held-out trip; the sdp method's driver model is estimated from
    the fold's training trips (not the held-out ones) unless driver.trips names others."""
    cycle = CycleConfig(name=trip, kind=CycleKind.catalog, trip_id=trip, catalog_dir=cfg.split.catalog_dir)
    driver = cfg.driver if cfg.driver.trips else dataclasses.replace(
        cfg.driver, trips=list(train), split=None, catalog_dir=cfg.split.catalog_dir)
    return dataclasses.replace(cfg, cycle=cycle, driver=driver, split=None)


def _rows(cfg: EvalConfig, trip: str, methods: dict[str, dict]) -> list[dict]:
    return [{"fold": cfg.split.fold, "trip": trip, "method": name, "agent": m.get("agent") or name,
             "seed": m.get("seed"), **{k: m.get(k) for k in ROW_KEYS}} for name, m in methods.items()]


def _per_method(frame: pd.DataFrame) -> dict[str, dict]:
    out = {}
    for name, g in frame.groupby("method", sort=False):
        pct, cost = g["pct_of_dp"].astype(float).tolist(), g["cost_total"].astype(float).tolist()
        seed = g["seed"].iloc[0]
        out[str(name)] = {"agent": str(g["agent"].iloc[0]), "seed": None if pd.isna(seed) else int(seed),
                          "trips": len(g), "median_pct_of_dp": statistics.median(pct), "worst_pct_of_dp": min(pct),
                          "median_cost_total": statistics.median(cost), "worst_cost_total": max(cost),
                          "median_soc_final": statistics.median(g["soc_final"].astype(float).tolist())}
    return out


def run(cfg: EvalConfig, out_dir: Path, run: StageRun) -> dict:
    t0 = time.perf_counter()
    trips = split_trips(cfg.split)
    client = eval_stage._read_client(cfg, run)
    sources = split_sources(client, f"{cfg.tracking.experiment_prefix}-train", trips.key, list(cfg.eval.agents))
    if not sources:
        print(f"hev eval: no FINISHED train run of split {trips.key} (hev train split=... split.fold={cfg.split.fold}); "
              "evaluating the baselines only")
    run.set_tags({"hev.split": trips.key, "hev.eval.policies": ",".join(s.name for s in sources)})
    rows: list[dict] = []
    for i, trip in enumerate(trips.held_out):
        summary = eval_stage.run(_trip_config(cfg, trip, trips.train), out_dir / "trips" / trip, StageRun(), sources=sources)
        rows += _rows(cfg, trip, summary["methods"])
        done = time.perf_counter() - t0
        print(f"hev eval: fold {cfg.split.fold}: [{i + 1}/{len(trips.held_out)}] {trip} done; elapsed {done:.0f} s, "
              f"ETA {done / (i + 1) * (len(trips.held_out) - i - 1):.0f} s")
    frame = pd.DataFrame(rows)
    atomic_write(out_dir / FOLD_TRIPS, lambda q: frame.to_csv(q, index=False))
    methods = _per_method(frame)
    for name, m in methods.items():
        run.log_metrics({f"{name}.{k}": v for k, v in m.items() if isinstance(v, (int, float)) and k != "seed"})
    run.log_artifact(out_dir / FOLD_TRIPS)
    return {"split": trips.key, "fold": cfg.split.fold, "held_out_households": list(trips.held_out_households),
            "held_out_trips": list(trips.held_out), "policies": {s.name: s.run_id for s in sources},
            "methods": methods, "fold_trips": FOLD_TRIPS, "wall_s": time.perf_counter() - t0}
