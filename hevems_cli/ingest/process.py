"""One file end to end: read -> validate -> segment -> resample/repair -> derive -> check.

Nothing is written here (a CSV's channels go to a temporary spill, removed at the end); each trip
is handed to the caller's `on_trip` as soon as it is made (the batch stages its file), and the
caller puts the trips in place only when the whole file passed, so a rejected file leaves no
output at all.
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd

from hevems_cli.catalog import trip_relpath
from hevems_cli.configs.ingest import Reader, SourceConfig, VehicleIdFrom
from hevems_cli.ingest import resample
from hevems_cli.ingest.readers import CSV_CHUNK_ROWS, RawLog, read_log
from hevems_cli.ingest.segment import Piece, keep, segment
from hevems_cli.ingest.units import CHECK_ONLY
from hevems_cli.ingest.validate import CleanLog, consistency, validate

# bump when a change to the code changes what a given file and config produce
INGEST_VERSION = "2"
# a trip file is TRIP_ID.parquet, written as .TRIP_ID.parquet.XXXXXXXX.tmp, maybe with a -XXXXXXXX
# collision suffix: ids up to 150 characters keep every such name under the 255 bytes of a file name
TRIP_ID_MAX = 150
VEHICLE_ID_MAX = 64
CONSISTENCY_COLUMNS = ("time_s", "speed_mps", "distance_m")  # what consistency() reads of a trip


@dataclass
class Trip:
    trip_id: str
    frame: pd.DataFrame
    metadata: dict
    row: dict  # the catalog row

    def renamed(self, trip_id: str) -> Trip:
        """The same trip under another id (a collision resolved by the store)."""
        return Trip(trip_id, self.frame, {**self.metadata, "trip_id": trip_id},
                    {**self.row, "trip_id": trip_id, "file": trip_relpath(trip_id)})


@dataclass
class FileResult:
    trips: list[Trip]
    rows_in: int
    trips_dropped_short: int
    counts: dict
    notes: list[str] = field(default_factory=list)


def shortened(text: str, limit: int) -> str:
    """`text` itself up to `limit` characters; longer, its first characters and a hash of the whole
    (the same text always gives the same short form, two long texts almost never the same)."""
    if len(text) <= limit:
        return text
    digest = hashlib.sha256(text.encode()).hexdigest()[:10]
    return f"{text[:limit - len(digest) - 1]}-{digest}"


def vehicle_id(path: Path, src: SourceConfig, limit: int = VEHICLE_ID_MAX) -> str:
    """The vehicle part of a trip id, from the file's place or the config (check_source validated
    the choice); characters outside [A-Za-z0-9_-] become '-' (the store resolves any clash); a
    part longer than `limit` is shortened (its start + a hash), so that a long file name
    gives a trip file name the file system accepts."""
    how = VehicleIdFrom(src.vehicle_id_from)
    vid = {VehicleIdFrom.dir: path.parent.name, VehicleIdFrom.stem: path.stem,
           VehicleIdFrom.stem_prefix: path.stem.split("_")[0], VehicleIdFrom.fixed: src.vehicle_id or ""}[how]
    return shortened(re.sub(r"[^A-Za-z0-9_-]", "-", vid) or "-", limit)


def start_label(t0: float, is_datetime: bool) -> tuple[str, str]:
    """(ISO start time as logged, compact id part)."""
    if is_datetime:
        d = datetime.fromtimestamp(t0, tz=UTC).replace(tzinfo=None)
        return d.isoformat(timespec="seconds"), d.strftime("%Y%m%dT%H%M%S")
    return f"{t0:.1f} s", f"{int(round(t0)):07d}s"


def content_sha256(frame: pd.DataFrame) -> str:
    h = hashlib.sha256()
    for c in frame.columns:
        h.update(c.encode())
        h.update(np.ascontiguousarray(frame[c].to_numpy(float)).tobytes())
    return h.hexdigest()


def _repairs(tv: np.ndarray, period: float) -> tuple[int, float, float]:
    gaps = np.diff(tv)
    big = gaps > 1.5 * period
    return int(big.sum()), float(np.sum(gaps[big] - period)), float(gaps.max(initial=0.0))


def _trip(clean: CleanLog, tv: np.ndarray, vv: np.ndarray, p: Piece, src: SourceConfig,
          ctx: dict) -> tuple[Trip, dict]:
    dt = src.resample_dt_s
    seg = src.segment
    t_a, t_b = float(tv[p.i0]), float(tv[p.i1])
    g = resample.grid(t_a, t_b, dt)
    ts, vs = tv[p.i0:p.i1 + 1], vv[p.i0:p.i1 + 1]
    speed = np.maximum(resample.resample(ts, vs, g, dt, clean.period_s), 0.0)
    frame = {"time_s": g - g[0], "speed_mps": speed,
             "accel_mps2": np.gradient(speed, dt) if len(g) > 1 else np.zeros(1)}
    frame["distance_m"] = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)])
    # every row of the window counts for the other channels, also rows whose speed was missing
    lo = int(np.searchsorted(clean.time_s, t_a, side="left"))
    hi = int(np.searchsorted(clean.time_s, t_b, side="right"))
    t_rows = clean.time_s[lo:hi]
    logged: dict[str, np.ndarray] = {}
    channel_gaps = []
    channel_repairs = 0
    for key in sorted(clean.channels.keys()):
        y = clean.channels.slice(key, lo, hi)
        vals, gaps, rep = resample.resample_channel(t_rows, y, g, dt, clean.period_s, seg.repair_max_s)
        if key in CHECK_ONLY:
            logged[key] = vals
            continue
        channel_repairs += rep
        if key in ("lat_deg", "lon_deg"):
            logged[key] = vals
        frame[key] = vals
        channel_gaps += [{"channel": key, "start_s": round(s, 1), "length_s": round(n, 1)} for s, n in gaps]
    df = pd.DataFrame(frame)
    n_rep, rep_s, max_gap = _repairs(ts, clean.period_s)
    iso, compact = start_label(t_a, ctx["is_datetime"])
    trip_id = shortened(f"{src.name}_{ctx['vehicle']}_{compact}", TRIP_ID_MAX)
    duration = float(g[-1] - g[0])
    dist_km = float(df["distance_m"].iloc[-1]) / 1000.0
    channels = [c for c in df.columns if c not in ("time_s", "speed_mps", "accel_mps2", "distance_m")]
    row = {
        "trip_id": trip_id, "source": src.name, "vehicle_id": ctx["vehicle"], "start_time": iso,
        "duration_s": duration, "distance_km": round(dist_km, 4), "samples": len(df),
        "max_speed_kmh": round(float(speed.max()) * 3.6, 2),
        "mean_speed_kmh": round(dist_km / duration * 3600.0, 2) if duration > 0 else 0.0,
        "idle_fraction": round(float((speed < seg.standstill_speed_mps).mean()), 4),
        "sample_rate_hz": round(1.0 / clean.period_s, 3), "resample_dt_s": dt,
        "repairs": n_rep, "repaired_s": round(rep_s, 1), "max_gap_s": round(max_gap, 1),
        "channel_repairs": channel_repairs, "channel_gaps_s": round(sum(c["length_s"] for c in channel_gaps), 1),
        "start_reason": p.start_reason, "end_reason": p.end_reason, "channels": ",".join(channels),
        "rows_in": hi - lo,  # the samples in [t_a, t_b] (time strictly increasing)
        "source_file": ctx["file"], "source_sha256": ctx["sha256"], "config_sha256": ctx["config_sha256"],
        "content_sha256": content_sha256(df), "file": trip_relpath(trip_id),
    }
    meta = {**{k: v for k, v in row.items() if k != "file"},
            "channel_gaps": json.dumps(channel_gaps), "ingest_version": INGEST_VERSION,
            "units": "SI; names carry the unit (speed_mps, p_engine_w, soc as a fraction)"}
    return Trip(trip_id, df, meta, row), logged


def process_file(path: Path, src: SourceConfig, reader: Reader, ctx: dict,
                 csv_chunk_rows: int = CSV_CHUNK_ROWS, work_dir: Path | None = None,
                 on_trip: Callable[[Trip], Trip] | None = None) -> FileResult:
    """All trips of one file, or `BadFile` (nothing of the file is kept). A CSV's channels are
    spilled to a temporary folder (in `work_dir`, else the system's) for the time of the call.
    `on_trip`: called on each trip as soon as it is made (the batch stages its file), returning
    the trip as kept; the trips in the result then hold only the columns the consistency checks
    read (time, speed, distance), so that a file's trips are not all held at 1 s in memory."""
    raw = read_log(path, src, reader, csv_chunk_rows, work_dir)
    try:
        return _process(path, raw, src, ctx, on_trip)
    finally:
        raw.channels.close()


def _process(path: Path, raw: RawLog, src: SourceConfig, ctx: dict, on_trip) -> FileResult:
    clean = validate(raw, src)
    ok = np.isfinite(clean.speed_mps)
    every = bool(ok.all())  # the usual case: no copy of the whole time and speed arrays
    tv, vv = (clean.time_s, clean.speed_mps) if every else (clean.time_s[ok], clean.speed_mps[ok])
    del ok
    full_vid = vehicle_id(path, src, VEHICLE_ID_MAX * 100)
    ctx = {**ctx, "vehicle": vehicle_id(path, src), "is_datetime": raw.start_is_datetime}
    pieces = segment(tv, vv, src.segment)
    kept = [p for p in pieces if keep(tv, vv, p, src.segment)]
    trips, logged = [], []
    for p in kept:
        trip, lg = _trip(clean, tv, vv, p, src, ctx)
        if on_trip is not None:
            trip = on_trip(trip)
            trip.frame = trip.frame[list(CONSISTENCY_COLUMNS)].copy()
        trips.append(trip)
        logged.append(lg)
    notes = list(clean.notes)
    if ctx["vehicle"] != full_vid:
        notes.append(f"vehicle id shortened to {ctx['vehicle']!r} ({len(full_vid)} characters from the file "
                     f"name: trip file names must stay under the file system's 255 bytes)")
    if trips:
        notes += consistency(path, src, [t.frame for t in trips], logged, clean)
    counts = dict(clean.counts)
    counts["splits_dropout"] = sum(p.end_reason == "dropout" for p in pieces)
    counts["splits_standstill"] = sum(p.end_reason == "standstill" for p in pieces)
    counts["repairs"] = sum(t.row["repairs"] for t in trips)
    counts["repaired_s"] = float(sum(t.row["repaired_s"] for t in trips))
    counts["channel_gaps_s"] = float(sum(t.row["channel_gaps_s"] for t in trips))
    if counts["repairs"]:
        notes.append(f"repaired {counts['repairs']} speed drop-out(s) ({counts['repaired_s']:g} s in all, "
                     f"each at most {src.segment.repair_max_s:g} s) by straight-line interpolation")
    if counts["splits_dropout"]:
        notes.append(f"{counts['splits_dropout']} drop-out(s) longer than {src.segment.repair_max_s:g} s "
                     f"split a trip")
    for t in trips:
        for gap in json.loads(t.metadata["channel_gaps"]):
            notes.append(f"{t.trip_id}: {gap['channel']} missing for {gap['length_s']:g} s from "
                         f"t={gap['start_s']:g} s, not repaired (longer than {src.segment.repair_max_s:g} s)")
    if not trips:
        notes.append(f"no trip of at least {src.segment.min_duration_s:g} s and "
                     f"{src.segment.min_distance_km:g} km")
    return FileResult(trips, len(raw.time_s), len(pieces) - len(kept), counts, notes)
