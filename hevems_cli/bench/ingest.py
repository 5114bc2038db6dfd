"""`hev bench ingest`: end-to-end ingest throughput on a generated 8-hour 10 Hz CAN/GPS log.

The file: 288,000 rows x 20 columns (`--quick`: one hour, 36,000 rows), one sheet, made by
`hevems_cli.bench.synthetic_logs` from the shipped CMAP trips (cached under .hev_cache/bench/, so its
generation is not timed). Variants, all on that same file in the same run:

- `pandas + openpyxl: read only` (the baseline): `pd.read_excel(path, engine="openpyxl")`;
- `fastexcel: read only`: the calamine reader alone, for reference;
- `hev ingest (fastexcel)`: the whole stage minus Hydra/MLflow start-up (`hevems_cli.ingest.batch
  .ingest_direct`): read, validate, segment, resample, derive, consistency checks, sha256 of the
  file, Parquet + catalog writes into a fresh folder;
- `hev ingest (openpyxl reader)`: the same pipeline with `ingest.reader=openpyxl`.

Targets (issue 3): the whole ingest faster than openpyxl alone reads the file (ratio > 1) and at
least 3x faster than the openpyxl-based ingest. Each variant runs `repeats` times (1 for the full
file, 3 for --quick); the median is reported.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import hashlib
import io
import os
import platform
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import fastexcel
import pandas as pd

from hevems_cli.bench import cpu_name
from hevems_cli.bench import synthetic_logs as gen
from hevems_cli.catalog import read_catalog
from hevems_cli.cycles import load_trip
from hevems_cli.ingest.batch import ingest_direct
from hevems_cli.io import write_json_atomic

ROWS_FULL = 8 * 3600 * 10
ROWS_QUICK = 3600 * 10


def _machine() -> str:
    cpu = cpu_name()
    import openpyxl  # a dev extra (the baseline reader): imported only when the benchmark runs

    return (f"{cpu}, Python {platform.python_version()}, pandas {pd.__version__}, "
            f"openpyxl {openpyxl.__version__}, fastexcel {fastexcel.__version__}")


def bench_file(rows: int, cache: Path = Path(".hev_cache/bench")) -> Path:
    """The generated log of `rows` 10 Hz rows (made once, then reused)."""
    key = hashlib.sha256(Path(gen.__file__).read_bytes() + str(rows).encode()).hexdigest()[:10]
    path = Path(cache) / f"can10hz_{rows}_{key}.xlsx"
    if path.exists():
        return path
    cat = read_catalog("data/catalog")
    cat = cat[cat["source"] == "cmap"].sort_values("trip_id")
    cycles, total = [], 0.0
    for tid in cat["trip_id"]:
        c = load_trip("data/catalog", tid)
        cycles.append(c)
        total += c.duration_s + 30.0
        if total * 10 >= rows:
            break
    print(f"generating {rows} rows from {len(cycles)} CMAP trips (once; cached in {path.parent}) ...", flush=True)
    one = gen.concat_cycles(cycles, idle_s=30.0)
    df = gen.make_log(one, dt.datetime(2007, 6, 22, 6, 0, 0), seed=8).iloc[:rows]
    assert len(df) == rows, f"not enough CMAP driving for {rows} rows"
    tmp = path.with_suffix(".tmp.xlsx")
    gen.write_xlsx(pd.DataFrame(df), tmp)
    tmp.replace(path)
    return path


def _timed(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(json_path: str | None = None, quick: bool = False) -> dict:
    rows = ROWS_QUICK if quick else ROWS_FULL
    repeats = 3 if quick else 1
    path = bench_file(rows)
    cols = len(pd.read_excel(path, engine="openpyxl", nrows=0).columns)
    cells = rows * cols
    work = Path(tempfile.mkdtemp(prefix="hev-bench-ingest-"))
    log = path.parent / f"{path.stem}.{os.getpid()}"
    log.mkdir(parents=True, exist_ok=True)
    # the ingest reads a folder: give it one holding only this file
    single = log / path.name
    if not single.exists():
        try:
            os.link(path, single)
        except OSError:
            shutil.copy(path, single)
    n = [0]

    def ingest(reader: str):
        def go():
            n[0] += 1
            with contextlib.redirect_stdout(io.StringIO()):  # the stage's one-line report, not timed output
                s = ingest_direct("can10hz", log, work / f"cat{n[0]}", work / f"run{n[0]}", reader=reader)
            assert s["files_ok"] == 1 and s["rows_in"] == rows, s
        return go

    print(f"hev bench ingest{' --quick' if quick else ''}: {rows} rows x {cols} columns ({cells:,} cells), "
          f"{path.stat().st_size / 1e6:.1f} MB, {repeats} run(s) each ...", flush=True)
    variants = [
        ("pandas + openpyxl: read only", lambda: pd.read_excel(path, engine="openpyxl")),
        ("fastexcel: read only", lambda: fastexcel.read_excel(str(path)).load_sheet(0).to_arrow()),
        ("hev ingest (fastexcel)", ingest("fastexcel")),
        ("hev ingest (openpyxl reader)", ingest("openpyxl")),
    ]
    results = {}
    for name, fn in variants:
        results[name] = _timed(fn, repeats)
        print(f"  {name}: {results[name]:.2f} s", flush=True)
    shutil.rmtree(work, ignore_errors=True)
    shutil.rmtree(log, ignore_errors=True)
    base_read = results["pandas + openpyxl: read only"]
    base_ingest = results["hev ingest (openpyxl reader)"]
    table = []
    for name, sec in results.items():
        table.append({"variant": name, "seconds": round(sec, 3), "rows_per_s": round(rows / sec),
                      "cells_per_s": round(cells / sec), "x_vs_openpyxl_read": round(base_read / sec, 2),
                      "x_vs_openpyxl_ingest": round(base_ingest / sec, 2)})
    ours = results["hev ingest (fastexcel)"]
    verdict = {"ingest_faster_than_openpyxl_read": ours < base_read,
               "ingest_3x_faster_than_openpyxl_ingest": base_ingest / ours >= 3.0}
    out = {"machine": _machine(), "command": f"hev bench ingest{' --quick' if quick else ''}",
           "file": {"rows": rows, "columns": cols, "cells": cells, "bytes": path.stat().st_size},
           "repeats": repeats, "results": table, "targets": verdict}
    print()
    print(f"machine: {out['machine']}")
    print(f"command: {out['command']}   file: {rows:,} rows x {cols} columns, {path.stat().st_size / 1e6:.1f} MB xlsx")
    print(f"{'variant':<30} {'s':>8} {'rows/s':>10} {'cells/s':>12} {'x openpyxl read':>16} {'x openpyxl ingest':>18}")
    for r in table:
        print(f"{r['variant']:<30} {r['seconds']:>8.2f} {r['rows_per_s']:>10,} {r['cells_per_s']:>12,} "
              f"{r['x_vs_openpyxl_read']:>16.2f} {r['x_vs_openpyxl_ingest']:>18.2f}")
    print(f"targets: ingest faster than openpyxl read: {verdict['ingest_faster_than_openpyxl_read']}; "
          f">= 3x faster than openpyxl ingest: {verdict['ingest_3x_faster_than_openpyxl_ingest']}")
    if json_path:
        write_json_atomic(Path(json_path), out)
    return out
