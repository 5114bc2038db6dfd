"""`hev bench ingest`: end-to-end ingest throughput on a generated 8-hour 10 Hz CAN/GPS log.

The file: 288,000 rows x 20 columns (`--quick`: one hour, 36,000 rows), one sheet, made by
`hevems_cli.ingest.synthetic` from the shipped CMAP trips (cached under .hev_cache/bench/, so its
generation is not timed). Variants, all on that same file in the same run:

- `pandas + openpyxl: read only` (the baseline): `pd.read_excel(path, engine="openpyxl")`;
- `fastexcel: read only`: the calamine reader alone, for reference;
- `hev ingest (fastexcel)`: the whole stage minus Hydra/MLflow start-up (`hevems_cli.ingest.batch
  .ingest_direct`): read, validate, segment, resample, derive, consistency checks, sha256 of the
  file, Parquet + catalog writes into a fresh folder;
- `hev ingest (openpyxl reader)`: the same pipeline with `ingest.reader=openpyxl`.

Then peak memory (issue 29, item 11): the peak RSS (VmHWM) of a fresh process ingesting one 10 Hz
CSV of 1e5, 1e6 and 3e6 rows (`--quick`: 1e4, 1e5, 3e5), read in chunks (`ingest.csv_chunk_rows`)
against the parser reading the whole file at once, with each size's growth over the smallest and
the slope in bytes per extra row, and the peak of the throughput table's workbook
(`memory_table`, `bench_csv`).

Targets (issue 3): the whole ingest faster than openpyxl alone reads the file (ratio > 1) and at
least 3x faster than the openpyxl-based ingest. Each variant runs `repeats` times (`--repeats`,
default 3), the variants taking turns within each repeat, so a ratio is taken within one repeat
(both sides under the same load); seconds and ratios are reported as median [min, max].
"""

from __future__ import annotations

import contextlib
import datetime as dt
import hashlib
import io
import os
import shutil
import statistics
import tempfile
from pathlib import Path

import fastexcel
import pandas as pd

from hevems_cli.bench.harness import DEFAULT_REPEATS, machine, python, spread, spread_text, timed, version
from hevems_cli.catalog import read_catalog
from hevems_cli.cycles import load_trip
from hevems_cli.ingest import synthetic as gen
from hevems_cli.ingest.batch import ingest_direct
from hevems_cli.io import write_json_atomic

ROWS_FULL = 8 * 3600 * 10
ROWS_QUICK = 3600 * 10


def _machine() -> str:
    import openpyxl  # a dev extra (the baseline reader): imported only when the benchmark runs

    return machine(python(), version(pd), version(openpyxl), version(fastexcel))


def bench_file(rows: int, cache: Path = Path(".hev_cache/bench")) -> Path:
    """The generated log of `rows` 10 Hz rows (made once, then reused)."""
    key = hashlib.sha256(Path(gen.__file__).read_bytes() + str(rows).encode()).hexdigest()[:10]
    path = Path(cache) / f"can10hz_{rows}_{key}.xlsx"
    if path.exists():
        return path
    print(f"generating {rows} rows from the CMAP trips (once; cached in {path.parent}) ...", flush=True)
    df = _cmap_log(rows)
    assert len(df) == rows, f"not enough CMAP driving for {rows} rows"
    tmp = path.with_suffix(".tmp.xlsx")
    gen.write_xlsx(pd.DataFrame(df), tmp)
    tmp.replace(path)
    return path


MEMORY_ROWS = (100_000, 1_000_000, 3_000_000)
MEMORY_ROWS_QUICK = (10_000, 100_000, 300_000)
BLOCK_ROWS = 36_000  # an hour of 10 Hz driving, repeated to make the memory benchmark's CSVs
BLOCK_GAP_S = 600.0  # parked between the repeats (longer than trip_gap_s: each hour is its own trip)


def bench_csv(rows: int, cache: Path = Path(".hev_cache/bench")) -> Path:
    """A 10 Hz CSV of `rows` rows: the first hour of bench_file's log, repeated (made once, cached)."""
    key = hashlib.sha256(Path(gen.__file__).read_bytes() + f"{rows} {BLOCK_ROWS} {BLOCK_GAP_S}".encode()).hexdigest()[:10]
    path = Path(cache) / f"can10hz_{rows}_{key}.csv"
    if path.exists():
        return path
    print(f"generating a {rows}-row CSV (once; cached in {path.parent}) ...", flush=True)
    block = _block()
    tmp = path.with_suffix(".tmp.csv")
    tmp.parent.mkdir(parents=True, exist_ok=True)
    step = pd.Timedelta(seconds=BLOCK_ROWS / 10.0 + BLOCK_GAP_S)
    # the channels as text once; each repeat only gets its own time stamps
    rest = block.drop(columns=gen.TIME_COL).to_csv(index=False, header=False, float_format="%.10g").splitlines()
    with open(tmp, "w") as f:
        f.write(",".join(block.columns) + "\n")
        for i, lo in enumerate(range(0, rows, BLOCK_ROWS)):
            n = min(BLOCK_ROWS, rows - lo)
            stamps = (block[gen.TIME_COL].iloc[:n] + i * step).dt.strftime("%Y-%m-%d %H:%M:%S.%f").str[:-3]
            f.write("".join(f"{ts},{line}\n" for ts, line in zip(stamps, rest[:n], strict=True)))
    tmp.replace(path)
    return path


def _cmap_log(rows: int) -> pd.DataFrame:
    """The first `rows` rows of the generated 10 Hz log: the shipped CMAP trips in id order, 30 s
    idle between them (the drive every bench file and block is cut from)."""
    cat = read_catalog("data/catalog")
    cat = cat[cat["source"] == "cmap"].sort_values("trip_id")
    cycles, total = [], 0.0
    for tid in cat["trip_id"]:
        c = load_trip("data/catalog", tid)
        cycles.append(c)
        total += c.duration_s + 30.0
        if total * 10 >= rows:
            break
    df = gen.make_log(gen.concat_cycles(cycles, idle_s=30.0), dt.datetime(2007, 6, 22, 6, 0, 0), seed=8)
    return df.iloc[:rows].reset_index(drop=True)


def _block() -> pd.DataFrame:
    """One hour of the generated 10 Hz log (the same drive as bench_file's first hour)."""
    return _cmap_log(BLOCK_ROWS)


_PEAK = """
import contextlib, io, json, re, sys
from hevems_cli.ingest.batch import ingest_direct
s = None
if sys.argv[1] != "-":
    with contextlib.redirect_stdout(io.StringIO()):
        s = ingest_direct("can10hz", sys.argv[1], sys.argv[2], sys.argv[3], csv_chunk_rows=int(sys.argv[4]))
hwm = re.search(r"VmHWM:\\s+(\\d+) kB", open("/proc/self/status").read())
print(json.dumps({"peak_kb": int(hwm.group(1)), "summary": s}))
"""


def peak_mb(log: Path | None, work: Path, chunk_rows: int) -> float:
    """Peak resident memory (MB) of a fresh process that ingests the folder `log` (None: only
    imports the ingest). VmHWM, the peak of the process's own address space: ru_maxrss would also
    count this (parent) process's memory at the fork, which Linux carries over the exec."""
    import json
    import subprocess
    import sys

    args = ["-", "-", "-", "0"] if log is None else [str(log), str(work / "cat"), str(work / "run"), str(chunk_rows)]
    r = subprocess.run([sys.executable, "-c", _PEAK, *args], capture_output=True, text=True, check=True)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    if log is not None:
        assert out["summary"]["files_ok"] == 1, out["summary"]
    shutil.rmtree(work, ignore_errors=True)
    return out["peak_kb"] / 1024.0


def _slope(rows: list[dict], key: str, i: int) -> float:
    """Bytes of peak RSS per extra row from size i-1 to size i."""
    a, b = rows[i - 1], rows[i]
    return round((b[key] - a[key]) * 2**20 / (b["rows"] - a["rows"]), 1)


def memory_table(sizes: tuple[int, ...], xlsx: Path | None = None) -> dict:
    """Peak RSS per CSV size, chunked (the default ingest.csv_chunk_rows) against the parser reading
    the whole file at once (csv_chunk_rows=0); the slope in bytes per extra row; one workbook."""
    from hevems_cli.configs.ingest import IngestOptions

    chunk = IngestOptions().csv_chunk_rows
    work = Path(tempfile.mkdtemp(prefix="hev-bench-mem-"))
    floor = peak_mb(None, work / "floor", 0)
    rows = []
    for n in sizes:
        path = bench_csv(n)
        log = work / f"log{n}"
        log.mkdir(parents=True, exist_ok=True)
        shutil.copy(path, log / f"MEM_{path.name.split('_', 2)[1]}.csv")
        whole = peak_mb(log, work / f"w{n}", 0)
        chunked = peak_mb(log, work / f"c{n}", chunk)
        shutil.rmtree(log, ignore_errors=True)
        rows.append({"rows": n, "csv_mb": round(path.stat().st_size / 1e6, 1), "peak_mb_whole": round(whole, 1),
                     "peak_mb_chunked": round(chunked, 1), "x_less_memory": round(whole / chunked, 2)})
        print(f"  {n:>9,} rows: whole {whole:.0f} MB, chunked {chunked:.0f} MB", flush=True)
    book = None
    if xlsx is not None:
        log = work / "xlsx"
        log.mkdir(parents=True, exist_ok=True)
        shutil.copy(xlsx, log / xlsx.name)
        book = {"file": xlsx.name, "mb": round(xlsx.stat().st_size / 1e6, 1), "peak_mb": round(peak_mb(log, work / "x", chunk), 1)}
    shutil.rmtree(work, ignore_errors=True)
    base = rows[0]
    for i, r in enumerate(rows):
        r["growth_whole"] = round(r["peak_mb_whole"] / base["peak_mb_whole"], 2)
        r["growth_chunked"] = round(r["peak_mb_chunked"] / base["peak_mb_chunked"], 2)
        r["bytes_per_row_chunked"] = _slope(rows, "peak_mb_chunked", i) if i else None
        r["bytes_per_row_whole"] = _slope(rows, "peak_mb_whole", i) if i else None
    first, last = rows[0], rows[-1]
    overall = round((last["peak_mb_chunked"] - first["peak_mb_chunked"]) * 2**20 / (last["rows"] - first["rows"]), 1)
    return {"chunk_rows": chunk, "import_floor_mb": round(floor), "rows": rows, "bytes_per_row_chunked": overall,
            "xlsx": book}


def print_memory(mem: dict) -> None:
    print(f"peak RSS (VmHWM) of one `hev ingest` process per CSV size (10 Hz, 20 columns; imports alone: "
          f"{mem['import_floor_mb']} MB); chunked = ingest.csv_chunk_rows={mem['chunk_rows']}, whole = 0 "
          f"(the parser reads the file at once)")
    print(f"{'rows':>10} {'CSV MB':>8} {'whole MB':>9} {'chunked MB':>11} {'x less':>7} "
          f"{'growth whole':>13} {'growth chunked':>15} {'B/row whole':>12} {'B/row chunked':>14}")
    for r in mem["rows"]:
        bw = "" if r["bytes_per_row_whole"] is None else f"{r['bytes_per_row_whole']:.1f}"
        bc = "" if r["bytes_per_row_chunked"] is None else f"{r['bytes_per_row_chunked']:.1f}"
        print(f"{r['rows']:>10,} {r['csv_mb']:>8.1f} {r['peak_mb_whole']:>9.0f} {r['peak_mb_chunked']:>11.0f} "
              f"{r['x_less_memory']:>7.2f} {r['growth_whole']:>13.2f} {r['growth_chunked']:>15.2f} {bw:>12} {bc:>14}")
    first, last = mem["rows"][0]["rows"], mem["rows"][-1]["rows"]
    print(f"chunked slope {first:,} -> {last:,} rows: {mem['bytes_per_row_chunked']:.1f} bytes per extra row "
          f"(B/row: the peak's growth from the size above, per extra row)")
    if mem.get("xlsx"):
        x = mem["xlsx"]
        print(f"workbook {x['file']} ({x['mb']:.1f} MB .xlsx, one sheet, read whole by calamine): peak {x['peak_mb']:.0f} MB")


def _run_variants(variants, repeats: int) -> dict[str, list[float]]:
    """Seconds per variant and repeat; the variants take turns within each repeat."""
    seconds: dict[str, list[float]] = {name: [] for name, _fn in variants}
    for r in range(repeats):
        for name, fn in variants:
            seconds[name].append(timed(fn))
            print(f"  repeat {r + 1}/{repeats} {name}: {seconds[name][-1]:.2f} s", flush=True)
    return seconds


def _rows(seconds: dict[str, list[float]], rows: int, cells: int) -> list[dict]:
    """One row per variant: median seconds and throughput, and its ratios to both baselines per repeat."""
    base_read = seconds["pandas + openpyxl: read only"]
    base_ingest = seconds["hev ingest (openpyxl reader)"]
    table = []
    for name, secs in seconds.items():
        med = statistics.median(secs)
        x_read = [b / s for b, s in zip(base_read, secs, strict=True)]
        x_ingest = [b / s for b, s in zip(base_ingest, secs, strict=True)]
        table.append({"variant": name, "seconds": round(med, 3), "seconds_spread": spread(secs),
                      "rows_per_s": round(rows / med), "cells_per_s": round(cells / med),
                      "x_vs_openpyxl_read": round(statistics.median(x_read), 2), "x_vs_openpyxl_read_spread": spread(x_read),
                      "x_vs_openpyxl_read_text": spread_text(x_read),
                      "x_vs_openpyxl_ingest": round(statistics.median(x_ingest), 2),
                      "x_vs_openpyxl_ingest_spread": spread(x_ingest), "x_vs_openpyxl_ingest_text": spread_text(x_ingest)})
    return table


def main(json_path: str | None = None, quick: bool = False, repeats: int | None = None) -> dict:
    rows = ROWS_QUICK if quick else ROWS_FULL
    repeats = repeats or DEFAULT_REPEATS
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
    seconds = _run_variants(variants, repeats)
    shutil.rmtree(work, ignore_errors=True)
    shutil.rmtree(log, ignore_errors=True)
    table = _rows(seconds, rows, cells)
    ours = next(r for r in table if r["variant"] == "hev ingest (fastexcel)")
    # the targets on the worst repeat: a verdict the noise cannot flip
    verdict = {"ingest_faster_than_openpyxl_read": ours["x_vs_openpyxl_read_spread"]["min"] > 1.0,
               "ingest_3x_faster_than_openpyxl_ingest": ours["x_vs_openpyxl_ingest_spread"]["min"] >= 3.0}
    command = f"hev bench ingest{' --quick' if quick else ''} --repeats {repeats}"
    out = {"machine": _machine(), "command": command,
           "file": {"rows": rows, "columns": cols, "cells": cells, "bytes": path.stat().st_size},
           "repeats": repeats, "results": table, "targets": verdict}
    print()
    print(f"machine: {out['machine']}")
    print(f"command: {out['command']}   file: {rows:,} rows x {cols} columns, {path.stat().st_size / 1e6:.1f} MB xlsx")
    print(f"{repeats} repeat(s); s, rows/s and cells/s of the median; ratios per repeat as median [min, max]")
    print(f"{'variant':<30} {'s':>8} {'rows/s':>10} {'cells/s':>12} {'x openpyxl read':>22} {'x openpyxl ingest':>22}")
    for r in table:
        print(f"{r['variant']:<30} {r['seconds']:>8.2f} {r['rows_per_s']:>10,} {r['cells_per_s']:>12,} "
              f"{r['x_vs_openpyxl_read_text']:>22} {r['x_vs_openpyxl_ingest_text']:>22}")
    print(f"targets (worst repeat): ingest faster than openpyxl read: {verdict['ingest_faster_than_openpyxl_read']} "
          f"({ours['x_vs_openpyxl_read_spread']['min']:.2f}x); >= 3x faster than openpyxl ingest: "
          f"{verdict['ingest_3x_faster_than_openpyxl_ingest']} ({ours['x_vs_openpyxl_ingest_spread']['min']:.2f}x)")
    print()
    out["memory"] = memory_table(MEMORY_ROWS_QUICK if quick else MEMORY_ROWS, path)
    print_memory(out["memory"])
    if json_path:
        write_json_atomic(Path(json_path), out)
    return out


def memory_main(quick: bool = False, json_path: str | None = None) -> dict:
    """The peak-memory table alone, with its machine and command (`hev bench ingest` runs it after
    the throughput table): `python -m hevems_cli.bench.ingest --memory [--quick]`."""
    book = bench_file(ROWS_QUICK)
    mem = memory_table(MEMORY_ROWS_QUICK if quick else MEMORY_ROWS, book)
    out = {"machine": _machine(), "command": f"python -m hevems_cli.bench.ingest --memory{' --quick' if quick else ''}",
           "memory": mem}
    print()
    print(f"machine: {out['machine']}")
    print(f"command: {out['command']}")
    print_memory(mem)
    if json_path:
        write_json_atomic(Path(json_path), out)
    return out


if __name__ == "__main__":
    import sys

    if "--memory" in sys.argv:
        memory_main(quick="--quick" in sys.argv)
    else:
        main(quick="--quick" in sys.argv)
