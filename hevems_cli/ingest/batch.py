"""An ingest batch as a library call: sources and files in, trips + catalog out (docs/ingest.md).

`run_ingest(cfg)` is everything `hev ingest` does except its artefacts and tracking (the stage,
pipelines/ingest.py, adds those); `ingest_direct(...)` is the same without Hydra for tests and
benchmarks. The output folder is locked for the whole batch (store.locked), so two ingests into
one folder run one after the other and neither loses the other's trips.
"""

from __future__ import annotations

import errno
import importlib.util
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from omegaconf import OmegaConf
from tqdm import tqdm

from hevems_cli.configs.common import TrackingConfig
from hevems_cli.configs.ingest import IngestConfig, IngestOptions, Reader, SourceConfig
from hevems_cli.errors import InputError, OutputWriteError
from hevems_cli.ingest.files import config_sha256, list_files
from hevems_cli.ingest.problems import BadFile
from hevems_cli.ingest.process import process_file
from hevems_cli.ingest.readers import check_source
from hevems_cli.ingest.store import Store, file_key, locked
from hevems_cli.io import sha256_file, write_json_atomic
from hevems_cli.paths import CONF_DIR

COUNTS = ("duplicates_dropped", "duplicate_times_dropped", "speed_out_of_range", "accel_spikes", "gps_jumps",
          "splits_dropout", "splits_standstill", "repairs")
PER_FILE = ("rows_in", "rows_out", "trips_dropped_short", "repaired_s", *COUNTS)


@dataclass
class IngestResult:
    """What one batch did: per-file reports, the running totals, the store as saved."""

    store: Store
    totals: dict
    reports: list[dict] = field(default_factory=list)
    saved: list[str] = field(default_factory=list)
    strict_error: BadFile | None = None

    def summary(self, wall_s: float) -> dict:
        t = {**self.totals, "repaired_s": round(self.totals["repaired_s"], 1)}
        return {**t, "catalog_trips": int(len(self.store.catalog)),
                "catalog_files_written": len(self.store.written), "catalog_dir": str(self.store.root.resolve()),
                "trips_unreadable": len(self.store.unreadable_trips), "wall_s": wall_s}

    def lines(self) -> list[str]:
        """The stage's report: one line per rejected file, then the summary line."""
        out = [f"hev ingest: rejected {r['file']}: {r['reason']}" for r in self.reports if r.get("status") == "rejected"]
        if self.store.unreadable_trips:
            out.append(f"hev ingest: {len(self.store.unreadable_trips)} unreadable trip file(s) left out of the "
                       f"rebuilt catalog: {', '.join(self.store.unreadable_trips[:5])}")
        t, s = self.totals, self.store
        out.append(f"ingest: {t['files_in']} file(s): {t['files_ok']} ok ({t['files_unchanged']} unchanged), "
                   f"{t['files_rejected']} rejected; {t['trips']} trip(s) ({t['trips_written']} written, "
                   f"{t['trips_dropped_short']} too short dropped); rows {t['rows_in']} -> {t['rows_out']}; "
                   f"catalog {s.root} ({len(s.catalog)} trips, {len(s.written)} file(s) written"
                   f"{': ' + ', '.join(self.saved) if self.saved else ''})")
        return out


def load_source(name: str) -> SourceConfig:
    """conf/ingest/source/NAME.yaml as a typed SourceConfig."""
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


def _check_reader(reader: Reader) -> None:
    if Reader(reader) == Reader.openpyxl and importlib.util.find_spec("openpyxl") is None:
        # a dev extra: only the benchmark's reference reader needs it
        raise InputError("ingest.reader=openpyxl: openpyxl is not installed (pip install openpyxl)")


def _new_totals(files_in: int) -> dict:
    return {"files_in": files_in, "files_ok": 0, "files_rejected": 0, "files_unchanged": 0, "trips": 0,
            "trips_written": 0, "trips_dropped_short": 0, "rows_in": 0, "rows_out": 0, "repaired_s": 0.0,
            **{k: 0 for k in COUNTS}}


def _take_unchanged(res: IngestResult, key: str, prev: dict, strict: bool) -> bool:
    """Count a file the manifest already has; True when strict mode must stop on it."""
    t = res.totals
    t["files_unchanged"] += 1
    t["files_ok" if prev["status"] == "ok" else "files_rejected"] += 1
    for k in PER_FILE:
        t[k] += prev.get("counts", {}).get(k, prev.get(k, 0))
    t["trips"] += len(prev.get("trips", []))
    res.reports.append({**prev, "file": key, "unchanged": True})
    if prev["status"] != "ok" and strict:  # known bad is still bad
        res.strict_error = BadFile(prev.get("reason", "rejected before"))
        return True
    return False


def _reject(res: IngestResult, entry: dict, exc: BadFile, strict: bool) -> bool:
    """Quarantine one file (its trips, if any, leave the catalog); True when strict mode must stop."""
    key = entry["file"]
    res.store.record(key, {**entry, "status": "rejected", "reason": str(exc), "trips": [], "counts": {}}, [],
                     {**exc.record(key), "sha256": entry["sha256"]})
    res.totals["files_rejected"] += 1
    res.reports.append({**entry, "status": "rejected", "reason": str(exc)})
    res.strict_error = exc if strict else None
    return strict


def unreadable(path: Path, exc: OSError) -> BadFile:
    """A file the system will not read (its name too long, no permission, an I/O error): a bad file."""
    return BadFile(f"{path}: cannot read ({exc.strerror or type(exc).__name__}"
                   f"{', file name of ' + str(len(path.name.encode())) + ' bytes' if exc.errno == errno.ENAMETOOLONG else ''})")


def _ingest_file(res: IngestResult, src: SourceConfig, path: Path, key: str, sha: str, opts: IngestOptions) -> bool:
    """Read one changed file into the store; True when strict mode must stop on it."""
    store, t = res.store, res.totals
    csha = config_sha256(src)
    entry = {"file": key, "source": src.name, "sha256": sha, "config_sha256": csha}
    staging = store.staging(key)  # each trip is written as it is made, renamed into place at the end
    try:
        out = process_file(path, src, opts.reader, {"file": key, "sha256": sha, "config_sha256": csha},
                           opts.csv_chunk_rows, on_trip=staging.add)
    except BaseException as exc:
        staging.discard()
        if isinstance(exc, BadFile):
            return _reject(res, entry, exc, opts.strict)
        if isinstance(exc, OSError) and not isinstance(exc, OutputWriteError):
            # an output write (a trip, the CSV's spill) stops the run; any other: the input file's
            return _reject(res, entry, unreadable(path, exc), opts.strict)
        raise
    trips = out.trips
    written = staging.commit()
    counts = {**{k: out.counts.get(k, 0) for k in COUNTS}, "repaired_s": out.counts.get("repaired_s", 0.0),
              "rows_in": out.rows_in, "rows_out": sum(tr.row["samples"] for tr in trips),
              "trips_dropped_short": out.trips_dropped_short}
    ids = [tr.trip_id for tr in trips]
    store.record(key, {**entry, "status": "ok", "trips": ids, "counts": counts, "notes": out.notes},
                 [tr.row for tr in trips], None)
    t["files_ok"] += 1
    t["trips"] += len(trips)
    t["trips_written"] += written
    for k, v in counts.items():
        t[k] += v
    res.reports.append({**entry, "status": "ok", "trips": ids, "notes": out.notes, "counts": counts})
    return False


def run_ingest(cfg: IngestConfig) -> IngestResult:
    """Every file of every source of `cfg` into the catalog folder `cfg.output`, under its lock."""
    _check_reader(cfg.ingest.reader)
    if cfg.ingest.csv_chunk_rows < 0:
        raise InputError(f"ingest.csv_chunk_rows: {cfg.ingest.csv_chunk_rows} (rows per chunk, >= 1; 0: the whole file)")
    todo = []
    for src, where in sources(cfg):
        check_source(src)
        todo += [(src, f) for f in list_files(where, src)]
    root = Path(cfg.output)
    quiet = not cfg.ingest.progress or bool(os.environ.get("HEV_NO_PROGRESS"))
    with locked(root, wait=cfg.ingest.wait_for_lock):
        res = IngestResult(Store.open(root, rebuild=cfg.ingest.rebuild_catalog), _new_totals(len(todo)))
        bar = tqdm(todo, desc="ingest", unit="file", disable=quiet, mininterval=0.5)
        for src, path in bar:
            key = file_key(path)
            bar.set_postfix_str(Path(key).name, refresh=False)
            try:
                sha = sha256_file(path)
            except OSError as exc:
                entry = {"file": key, "source": src.name, "sha256": None, "config_sha256": config_sha256(src)}
                if _reject(res, entry, unreadable(path, exc), cfg.ingest.strict):
                    break
                continue
            prev = res.store.unchanged(key, sha, config_sha256(src))
            stop = _take_unchanged(res, key, prev, cfg.ingest.strict) if prev is not None else \
                _ingest_file(res, src, path, key, sha, cfg.ingest)
            if stop:
                break
        bar.close()
        res.saved = res.store.save()
    return res


def ingest_direct(source: str | SourceConfig, input_path, output, run_dir, **options) -> dict:
    """The stage without Hydra or MLflow (tests, benchmarks): `source` is a conf/ingest/source name
    or a SourceConfig; `options` are IngestOptions fields. Writes `run_dir/report.json`, prints the
    stage's lines, raises in strict mode like the stage; returns the summary."""
    t0 = time.perf_counter()
    opts = {"progress": False, "plots": False, **options}
    src = load_source(source) if isinstance(source, str) else source
    cfg = IngestConfig(source=src, input=str(input_path) if input_path else None,
                       output=str(output), ingest=IngestOptions(**opts), tracking=TrackingConfig(enabled=False))
    res = run_ingest(cfg)
    write_json_atomic(Path(run_dir) / "report.json", res.reports)
    for line in res.lines():
        print(line)
    if res.strict_error is not None:
        raise InputError(f"strict mode: {res.strict_error}")
    return res.summary(time.perf_counter() - t0)
