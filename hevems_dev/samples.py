"""Rewrite the shipped synthetic 10 Hz sample logs (data/raw/can10hz_sample) from CMAP trips.

    python -m hevems_dev.samples [--out DIR] [--catalog-dir DIR]

Deterministic (fixed seeds, fixed workbook dates): a rerun gives the same bytes, so the shipped
catalog's manifest stays current. How a log is made: hevems_cli/ingest/synthetic.py.
tests/integration/lab/test_dev_samples.py checks that a rerun rewrites the shipped files byte for byte.
"""

from __future__ import annotations

import argparse
import datetime as dt
from pathlib import Path

import numpy as np
import pandas as pd

from hevems_cli.cycles import load_trip
from hevems_cli.ingest.synthetic import make_log, write_csv, write_xlsx

# The shipped samples: (file, sheets of (CMAP trip id, name)) -- short, clean trips of different vehicles
SAMPLES = [
    ("SYN01_2007-04-09.xlsx", [("cmap_4115957_1_20070409T185216", "Log")]),
    ("SYN02_2007-07-03.xlsx", [("cmap_4112082_1_20070703T142317", "Afternoon"),
                               ("cmap_4112082_1_20070703T191646", "Evening")]),
    ("SYN03_2007-03-13.csv", [("cmap_4116361_1_20070313T142010", "")]),
]


def make_samples(out: Path, catalog_dir: str = "data/catalog") -> list[Path]:
    """Rewrite the shipped sample logs from trips of the CMAP catalog (deterministic seeds)."""
    written = []
    for i, (name, parts) in enumerate(SAMPLES):
        frames, day = [], dt.datetime.strptime(name.split("_")[1].split(".")[0], "%Y-%m-%d")
        for j, (trip, _) in enumerate(parts):
            cyc = load_trip(catalog_dir, trip)
            start = dt.datetime.fromisoformat(cyc.metadata["start_time"]).time()
            frames.append(make_log(cyc, dt.datetime.combine(day, start), seed=100 * i + j))
        path = Path(out) / name
        if name.endswith(".csv"):
            written.append(write_csv(frames[0], path))
            continue
        df = pd.concat(frames, ignore_index=True)
        bounds = np.cumsum([0] + [len(f) for f in frames])
        sheets = [(p[1], slice(int(bounds[k]), int(bounds[k + 1]))) for k, p in enumerate(parts)]
        written.append(write_xlsx(df, path, sheets))
    return written


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    ap.add_argument("--out", default="data/raw/can10hz_sample")
    ap.add_argument("--catalog-dir", default="data/catalog")
    args = ap.parse_args(argv)
    for p in make_samples(Path(args.out), args.catalog_dir):
        print(f"wrote {p} ({p.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    main()
