"""A catalog of short synthetic trips for tests of splits and studies (DP on a 50 s trip: ms).

Households H01..Hnn, vehicle HOUSEHOLD_1 (and HOUSEHOLD_2 for every third household), `trips`
trips per vehicle of `duration_s` seconds: speed up to `peak_mps` and back, one shape per trip so
no two trips are equal. The catalog table has the columns the splits read (and `file`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hevems_cli.catalog import CATALOG, trip_relpath


def make_catalog(root: Path, households: int = 6, trips: int = 2, duration_s: int = 50,
                 peak_mps: float = 12.0) -> Path:
    root = Path(root)
    rows = []
    for h in range(1, households + 1):
        for v in [1, 2] if h % 3 == 0 else [1]:
            for i in range(trips):
                vid, day = f"H{h:02d}_{v}", 10 + i
                tid = f"tiny_{vid}_200701{day:02d}T0800"
                t = np.arange(duration_s + 1, dtype=float)
                speed = peak_mps * (0.6 + 0.1 * ((h + v + i) % 4)) * np.sin(np.pi * t / duration_s) ** 2
                path = root / trip_relpath(tid)
                path.parent.mkdir(parents=True, exist_ok=True)
                pd.DataFrame({"time_s": t, "speed_mps": speed}).to_parquet(path)
                rows.append({"trip_id": tid, "source": "tiny", "vehicle_id": vid,
                             "start_time": f"2007-01-{day:02d}T08:00:00", "duration_s": float(duration_s),
                             "file": trip_relpath(tid)})
    pd.DataFrame(rows).to_parquet(root / CATALOG)
    return root


def split_args(root: Path, k: int = 2) -> list[str]:
    """The overrides of a k-fold split of the tiny catalog at `root`."""
    return ["split=kfold_households", f"split.k={k}", f"split.catalog_dir={root}", "split.sources=[tiny]",
            "split.min_duration_s=10", "split.trips_per_vehicle_train=1", "split.trips_per_vehicle_held_out=1"]
