"""`hev ingest`: field logs -> validated 1 s Parquet trips and a catalog (docs/ingest.md).

`source=all` (the default) ingests every source in `ingest.all_sources` on its shipped logs;
`source=NAME input=FILE_OR_DIR` one source on any file or folder. A bad file is quarantined and
the batch goes on (`ingest.strict=true`: the first bad file stops the run, exit code 2).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from omegaconf import OmegaConf
from tqdm import tqdm

from hevems_cli.configs.ingest import IngestConfig, SourceConfig
from hevems_cli.errors import InputError
from hevems_cli.ingest.files import config_sha256, list_files
from hevems_cli.ingest.problems import BadFile
from hevems_cli.ingest.process import process_file
from hevems_cli.ingest.readers import check_source
from hevems_cli.ingest.store import QUARANTINE, Store, file_key
from hevems_cli.io import sha256_file, sha256_json, write_json_atomic
from hevems_cli.paths import CONF_DIR
from hevems_cli.tracking import StageRun

COUNTS = ("duplicates_dropped", "duplicate_times_dropped", "speed_out_of_range", "accel_spikes", "gps_jumps",
          "splits_dropout", "splits_standstill", "repairs")


def load_source(name: str) -> SourceConfig:
    path = CONF_DIR / "ingest" / "source" / f"{name}.yaml"
    if not path.exists():
        raise InputError(f"ingest.all_sources: no source '{name}' ({path} missing)")
    node = OmegaConf.merge(OmegaConf.structured(SourceConfig), OmegaConf.load(path))
    return OmegaConf.to_object(node)


def sources(cfg: IngestConfig) -> list[tuple[SourceConfig, str]]:
    if cfg.source.name != "all":
        return [(cfg.source, cfg.input or cfg.source.input)]
    if cfg.input:
        raise InputError("input: name a source too (source=cmap or source=can10hz) when giving input=")
    return [(s, s.input) for s in (load_source(n) for n in cfg.ingest.all_sources)]


def run(cfg: IngestConfig, out_dir: Path, run: StageRun) -> dict:
    t0 = time.perf_counter()
    if cfg.ingest.reader not in ("fastexcel", "openpyxl"):
        raise InputError(f"ingest.reader: '{cfg.ingest.reader}' is not fastexcel or openpyxl")
    if cfg.ingest.reader == "openpyxl":
        try:
            import openpyxl  # noqa: F401  (a dev extra: only the benchmark's reference reader needs it)
        except ImportError as exc:
            raise InputError("ingest.reader=openpyxl: openpyxl is not installed (pip install openpyxl)") from exc
    todo = []
    for src, where in sources(cfg):
        check_source(src)
        todo += [(src, f) for f in list_files(where, src)]
    store = Store.open(Path(cfg.output))
    totals = {"files_in": len(todo), "files_ok": 0, "files_rejected": 0, "files_unchanged": 0, "trips": 0,
              "trips_written": 0, "trips_dropped_short": 0, "rows_in": 0, "rows_out": 0, "repaired_s": 0.0,
              **{k: 0 for k in COUNTS}}
    reports = []
    strict_error = None
    quiet = not cfg.ingest.progress or bool(os.environ.get("HEV_NO_PROGRESS"))
    bar = tqdm(todo, desc="ingest", unit="file", disable=quiet, mininterval=0.5)
    for src, path in bar:
        key = file_key(path)
        bar.set_postfix_str(Path(key).name, refresh=False)
        sha = sha256_file(path)
        csha = config_sha256(src)
        prev = store.unchanged(key, sha, csha)
        if prev is not None:
            totals["files_unchanged"] += 1
            totals["files_ok" if prev["status"] == "ok" else "files_rejected"] += 1
            for k in ("rows_in", "rows_out", "trips_dropped_short", "repaired_s", *COUNTS):
                totals[k] += prev.get("counts", {}).get(k, prev.get(k, 0))
            totals["trips"] += len(prev.get("trips", []))
            reports.append({**prev, "file": key, "unchanged": True})
            if prev["status"] != "ok" and cfg.ingest.strict:  # known bad is still bad
                strict_error = BadFile(prev.get("reason", "rejected before"))
                break
            continue
        entry = {"file": key, "source": src.name, "sha256": sha, "config_sha256": csha}
        try:
            res = process_file(path, src, cfg.ingest.reader,
                               {"file": key, "sha256": sha, "config_sha256": csha})
        except BadFile as exc:
            rec = {**exc.record(key), "sha256": sha}
            store.record(key, {**entry, "status": "rejected", "reason": str(exc), "trips": [],
                               "counts": {}}, [], rec)
            totals["files_rejected"] += 1
            reports.append({**entry, "status": "rejected", "reason": str(exc)})
            if cfg.ingest.strict:
                strict_error = exc
                break
            continue
        written = sum(store.write_trip(t) for t in res.trips)
        rows_out = sum(len(t.frame) for t in res.trips)
        counts = {**{k: res.counts.get(k, 0) for k in COUNTS}, "repaired_s": res.counts.get("repaired_s", 0.0),
                  "rows_in": res.rows_in, "rows_out": rows_out, "trips_dropped_short": res.trips_dropped_short}
        store.record(key, {**entry, "status": "ok", "trips": [t.trip_id for t in res.trips], "counts": counts,
                           "notes": res.notes}, [t.row for t in res.trips], None)
        totals["files_ok"] += 1
        totals["trips"] += len(res.trips)
        totals["trips_written"] += written
        for k, v in counts.items():
            totals[k] += v
        reports.append({**entry, "status": "ok", "trips": [t.trip_id for t in res.trips], "notes": res.notes,
                        "counts": counts})
    bar.close()
    saved = store.save()
    write_json_atomic(out_dir / "report.json", reports)
    run.log_artifact(out_dir / "report.json")
    run.log_artifact(store.root / QUARANTINE)
    run.input_hash("files", sha256_json(sorted((r["file"], r["sha256"]) for r in reports)))
    if cfg.ingest.plots and len(store.catalog):
        from hevems_cli.ingest.plots import plot_catalog

        run.log_artifact(plot_catalog(store.catalog, out_dir / "trips.png"), "plots")
    for r in reports:
        if r.get("status") == "rejected":
            print(f"hev ingest: rejected {r['file']}: {r['reason']}")
    if strict_error is not None:
        raise InputError(f"strict mode: {strict_error}")
    totals["repaired_s"] = round(totals["repaired_s"], 1)
    summary = {
        **totals,
        "catalog_trips": int(len(store.catalog)),
        "catalog_files_written": len(store.written),
        "catalog_dir": str(store.root.resolve()),
        "wall_s": time.perf_counter() - t0,
    }
    print(f"ingest: {totals['files_in']} file(s): {totals['files_ok']} ok ({totals['files_unchanged']} unchanged), "
          f"{totals['files_rejected']} rejected; {totals['trips']} trip(s) ({totals['trips_written']} written, "
          f"{totals['trips_dropped_short']} too short dropped); rows {totals['rows_in']} -> {totals['rows_out']}; "
          f"catalog {store.root} ({len(store.catalog)} trips, {len(store.written)} file(s) written"
          f"{': ' + ', '.join(saved) if saved else ''})")
    return summary


def ingest_direct(source: str | SourceConfig, input_path, output, run_dir, **options) -> dict:
    """The stage without Hydra or MLflow (tests, benchmarks): `source` is a conf/ingest/source name
    or a SourceConfig; `options` are IngestOptions fields."""
    from hevems_cli.configs.common import TrackingConfig
    from hevems_cli.configs.ingest import IngestOptions

    opts = {"progress": False, "plots": False, **options}
    src = load_source(source) if isinstance(source, str) else source
    cfg = IngestConfig(source=src, input=str(input_path) if input_path else None,
                       output=str(output), ingest=IngestOptions(**opts), tracking=TrackingConfig(enabled=False))
    Path(run_dir).mkdir(parents=True, exist_ok=True)
    return run(cfg, Path(run_dir), StageRun())
