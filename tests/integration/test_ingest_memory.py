"""Peak memory of one CSV's ingest does not grow with the file (issue 29, item 11).

Each size is ingested by a fresh process (its `ru_maxrss` after the ingest), so the interpreter's
and the libraries' own memory is the same on both sides and cancels in the difference.

The margin, fixed before the first run: 4N rows may peak at most 30 MB above N rows (100 bytes
per extra row over the 3N = 300,000 extra). The whole-file ingest (main at 5ca6e1d: every mapped
channel of the file held as float64, the trips' 1 s frames held until the end) grows by about
270 bytes per row: on this test's files it peaked at 158 and 251 MB (+93 MB, fails). Now the
channels are spilled to disk chunk by chunk and each trip is written as it is made, leaving the
time and speed arrays (16 bytes per row) as what grows: 142 and 150 MB (+8 MB), on the shared
2-CPU dev machine. Chunks of 10,000 rows, so that the parser's own buffers are the same at both
sizes (at 100,000, N would be one chunk and 4N four).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

N = 100_000
MARGIN_MB = 30.0
CHUNK_ROWS = 10_000

# VmHWM, the peak RSS of this process's own address space: ru_maxrss would also count the parent's
# (pytest's) memory at the fork, which Linux carries over the exec into the child's maximum
_PEAK = """
import contextlib, io, json, re, sys
from hevems_cli.ingest.batch import ingest_direct
with contextlib.redirect_stdout(io.StringIO()):
    s = ingest_direct("can10hz", sys.argv[1], sys.argv[2], sys.argv[3], csv_chunk_rows=int(sys.argv[4]))
hwm = re.search(r"VmHWM:\\s+(\\d+) kB", open("/proc/self/status").read())
print(json.dumps({"peak_kb": int(hwm.group(1)), "summary": s}))
"""


def _tiled_csv(base: pd.DataFrame, rows: int, path: Path) -> Path:
    """`base` (a 10 Hz log) repeated an hour apart (one trip each) up to `rows` rows, as a CSV."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rest = base.drop(columns="Timestamp").to_csv(index=False, header=False, float_format="%.10g").splitlines()
    with open(path, "w") as f:
        f.write(",".join(base.columns) + "\n")
        for i, lo in enumerate(range(0, rows, len(base))):
            n = min(len(base), rows - lo)
            stamps = (base["Timestamp"].iloc[:n] + pd.Timedelta(hours=i)).dt.strftime("%Y-%m-%d %H:%M:%S.%f").str[:-3]
            f.write("".join(f"{ts},{line}\n" for ts, line in zip(stamps, rest[:n], strict=True)))
    return path


def _peak_mb(logs: Path, work: Path) -> tuple[float, dict]:
    r = subprocess.run([sys.executable, "-c", _PEAK, str(logs), str(work / "cat"), str(work / "run"), str(CHUNK_ROWS)],
                       capture_output=True, text=True, check=True)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    return out["peak_kb"] / 1024.0, out["summary"]


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads VmHWM from /proc (Linux)")
def test_peak_memory_of_a_csv_ingest_does_not_grow_with_the_file(tmp_path, ingest_base_log):
    base = ingest_base_log[["Timestamp", *[c for c in ingest_base_log.columns if c != "Timestamp"]]]
    peaks = {}
    for rows in (N, 4 * N):
        logs = tmp_path / f"logs{rows}"
        _tiled_csv(base, rows, logs / f"MEM_2007-04-09_{rows}.csv")
        peaks[rows], s = _peak_mb(logs, tmp_path / f"w{rows}")
        assert s["files_ok"] == 1 and s["rows_in"] == rows and s["trips"] >= rows // len(base), s
    growth = peaks[4 * N] - peaks[N]
    assert growth < MARGIN_MB, (f"peak RSS {peaks[N]:.0f} MB at {N} rows, {peaks[4 * N]:.0f} MB at {4 * N}: "
                                f"{growth * 2**20 / (3 * N):.0f} bytes per extra row")
