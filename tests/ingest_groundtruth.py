"""Segmentation against the CMAP survey's own trip table (trips.csv per vehicle folder).

A survey trip is matched by the ingested trip of the same vehicle that overlaps it most in time;
it counts as *the same trip* when both ends agree within `tol_s`. For matched trips the distance
error is (ingested - survey) / survey, the survey's `distance_total` being in miles.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hevems_cli.ingest.units import MPH_MPS

MILE_KM = MPH_MPS * 3.6


def load_truth(cmap_dir: Path) -> pd.DataFrame:
    rows = []
    for f in sorted(Path(cmap_dir).glob("*/trips.csv")):
        t = pd.read_csv(f, usecols=["start_ts", "end_ts", "distance_total"])
        t["vehicle_id"] = f.parent.name
        rows.append(t)
    truth = pd.concat(rows, ignore_index=True)
    truth["start"] = pd.to_datetime(truth["start_ts"])
    truth["end"] = pd.to_datetime(truth["end_ts"])
    truth["distance_km"] = truth["distance_total"] * MILE_KM
    return truth[["vehicle_id", "start", "end", "distance_km"]]


def match(catalog: pd.DataFrame, truth: pd.DataFrame, tol_s: float = 60.0) -> pd.DataFrame:
    """One row per survey trip: the best-overlapping ingested trip, end errors, distance error."""
    cat = catalog.copy()
    cat["start"] = pd.to_datetime(cat["start_time"])
    cat["end"] = cat["start"] + pd.to_timedelta(cat["duration_s"], unit="s")
    out = []
    for _, tr in truth.iterrows():
        cand = cat[cat["vehicle_id"] == tr["vehicle_id"]]
        lo = np.maximum(cand["start"].to_numpy(), np.datetime64(tr["start"]))
        hi = np.minimum(cand["end"].to_numpy(), np.datetime64(tr["end"]))
        overlap = (hi - lo) / np.timedelta64(1, "s")
        rec = {"vehicle_id": tr["vehicle_id"], "start": tr["start"], "truth_km": tr["distance_km"],
               "truth_s": (tr["end"] - tr["start"]).total_seconds(), "trip_id": None, "start_err_s": np.nan,
               "end_err_s": np.nan, "ingested_km": np.nan, "distance_err": np.nan, "matched": False}
        if len(cand) and overlap.max() > 0:
            best = cand.iloc[int(np.argmax(overlap))]
            rec.update(trip_id=best["trip_id"], ingested_km=best["distance_km"],
                       start_err_s=(best["start"] - tr["start"]).total_seconds(),
                       end_err_s=(best["end"] - tr["end"]).total_seconds())
            rec["matched"] = abs(rec["start_err_s"]) <= tol_s and abs(rec["end_err_s"]) <= tol_s
            if tr["distance_km"] > 0:
                rec["distance_err"] = (best["distance_km"] - tr["distance_km"]) / tr["distance_km"]
        out.append(rec)
    return pd.DataFrame(out)


def summary(m: pd.DataFrame) -> dict:
    ok = m[m["matched"]]
    err = ok["distance_err"].abs()
    return {
        "survey_trips": len(m), "matched": int(len(ok)),
        "within_1pct": int((err <= 0.01).sum()), "within_2pct": int((err <= 0.02).sum()),
        "within_5pct": int((err <= 0.05).sum()),
        "median_abs_distance_err_pct": round(float(err.median() * 100), 3) if len(ok) else float("nan"),
        "max_abs_distance_err_pct": round(float(err.max() * 100), 3) if len(ok) else float("nan"),
    }
