"""Validate a file's samples: time order, duplicates, physically impossible values, GPS jumps.

Fatal (the file is rejected, nothing of it is written): time going backwards, too many impossible
samples (a unit or mapping error rather than a few glitches). Repairable: exact duplicate rows and
repeated time stamps are dropped; an impossible speed, an isolated acceleration spike or a GPS jump
is flagged and removed, so that it becomes a drop-out for the segmentation/repair step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime

import numpy as np

from hevems_cli.configs.ingest import SourceConfig
from hevems_cli.ingest.columns import Columns
from hevems_cli.ingest.gps import EARTH_RADIUS_M, gps_jumps
from hevems_cli.ingest.problems import BadFile
from hevems_cli.ingest.readers import RawLog
from hevems_cli.ingest.steps import spikes, steps_over, sustained_blocks
from hevems_cli.ingest.units import ratio_hint

SUSTAINED_WINDOW_S = 1.0  # the time-scale check looks at speed changes over 1 s as stamped
SUSTAINED_MIN_WINDOWS = 10  # fewer offending windows than this never reject a file (one hard stop)


@dataclass
class CleanLog:
    """Samples in strictly increasing time; flagged values are NaN. The speed is held whole, the
    other channels in `channels` (in memory, or spilled to disk for a CSV: read them by slice)."""

    time_s: np.ndarray
    speed_mps: np.ndarray
    channels: Columns
    period_s: float  # nominal sample period (median step)
    counts: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def fmt_time(t: float, is_datetime: bool) -> str:
    if not is_datetime:
        return f"{t:.2f} s"
    return datetime.fromtimestamp(t, tz=UTC).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3]


def _drop_duplicates(raw: RawLog, notes: list[str], counts: dict) -> np.ndarray:
    """Indices to keep: the first of each time stamp; exact copies are counted apart from clashes."""
    t = raw.time_s
    same = np.flatnonzero(np.diff(t) == 0) + 1
    keep = np.ones(len(t), dtype=bool)
    keep[same] = False
    exact = 0
    if len(same):
        # equal to the previous row in every mapped channel (NaN equal to NaN): a logger repeat
        eq = np.ones(len(same), dtype=bool)
        for key in raw.channels.keys():
            a, b = raw.channels.take(key, same), raw.channels.take(key, same - 1)
            eq &= (a == b) | (np.isnan(a) & np.isnan(b))
        exact = int(eq.sum())
        clash = len(same) - exact
        if exact:
            notes.append(f"dropped {exact} duplicated row(s) (first at {raw.where(int(same[eq][0]))})")
        if clash:
            i = int(same[~eq][0])
            notes.append(f"dropped {clash} row(s) repeating a time stamp with different values "
                         f"(first at {raw.where(i)}); kept the first of each")
    counts["duplicates_dropped"] = exact
    counts["duplicate_times_dropped"] = len(same) - exact
    return keep


def _check_order(raw: RawLog, column: str) -> None:
    d = np.diff(raw.time_s)
    back = np.flatnonzero(d < 0)
    if len(back):
        i = int(back[0]) + 1
        dt = -float(d[i - 1])
        raise BadFile(
            f"{raw.path}: time goes backwards at {raw.where(i)}: {fmt_time(raw.time_s[i], raw.start_is_datetime)} "
            f"after {fmt_time(raw.time_s[i - 1], raw.start_is_datetime)} (by {dt:.3g} s; {len(back)} such step(s))",
            row=raw.row_at(i), column=column,
        )


def _check_time_scale(raw: RawLog, src: SourceConfig, t: np.ndarray, v: np.ndarray, period: float) -> None:
    """Reject a file whose speed changes faster than a car can over most of its driving: the samples
    are further apart than their time stamps say (1 Hz logs stamped at 10 Hz would otherwise
    give trips ten times too short)."""
    vc = src.validate
    bad = windows = 0
    for a in sustained_blocks(t, v, period, src.segment.standstill_speed_mps, SUSTAINED_WINDOW_S):
        bad += int((a > vc.sustained_accel_mps2).sum())
        windows += len(a)
    if bad < SUSTAINED_MIN_WINDOWS or bad <= vc.sustained_max_fraction * windows:
        return
    # rejected: the whole-file figures for the message (a second pass, holding every window's value)
    a = np.concatenate(list(sustained_blocks(t, v, period, src.segment.standstill_speed_mps, SUSTAINED_WINDOW_S)))
    col, tcol = src.columns["speed_mps"], src.time.column
    p99 = float(np.percentile(a, 99))
    raise BadFile(
        f"{raw.path}: column '{col.column}' (columns.speed_mps) against time column '{tcol}' (time.column, "
        f"a sample every {period:.3g} s): the speed changes faster than {vc.sustained_accel_mps2:g} m/s2 over "
        f"{bad / len(a):.0%} of the 1 s windows of driving (99th percentile {p99:.1f} m/s2), which a car "
        f"cannot: the samples are further apart than stamped (a 1 Hz log stamped at {1 / period:.3g} Hz?); "
        f"fix the time column or time.unit (limit: validate.sustained_accel_mps2)", column=tcol)


def validate(raw: RawLog, src: SourceConfig) -> CleanLog:
    """The clean log of `raw`, or BadFile. Takes over raw's channels (changed in place: the caller
    closes raw.channels, which is also the clean log's)."""
    notes = list(raw.notes)
    counts: dict[str, int] = {}
    _check_order(raw, src.time.column)
    keep = _drop_duplicates(raw, notes, counts)
    every = bool(keep.all())
    t = raw.time_s if every else raw.time_s[keep]
    if len(t) < 2:
        raise BadFile(f"{raw.path}: fewer than 2 samples after dropping duplicates")
    chans = raw.channels  # taken over, not copied: the file's samples are held once (or spilled)
    if not every:
        chans.compact(keep)
    v = chans.pop("speed_mps")
    if np.isfinite(v).sum() < 2:  # nothing to segment: a wrong column, not a file without trips
        col = src.columns["speed_mps"].column
        raise BadFile(f"{raw.path}: column '{col}' (columns.speed_mps): no speed values "
                      f"({int(np.isfinite(v).sum())} of {len(v)} rows hold a number)", column=col)
    period = float(np.median(np.diff(t), overwrite_input=True))  # sorts its own temporary in place
    vc = src.validate

    missing = int(np.isnan(v).sum())
    vmax = vc.speed_max_kmh / 3.6
    out_of_range = np.isfinite(v) & ((v < 0) | (v > vmax))
    spike = np.zeros(len(v), dtype=bool)
    spike[spikes(t, v, np.isfinite(v) & ~out_of_range, vc.accel_max_mps2)] = True
    flagged = out_of_range | spike
    n_valid = max(int(np.isfinite(v).sum()), 1)
    if flagged.sum() > vc.max_flagged_fraction * n_valid:
        i = int(np.flatnonzero(flagged)[0])
        row = raw.row_at(i if every else int(np.flatnonzero(keep)[i]))
        col = src.columns["speed_mps"]
        worst = float(np.nanmax(np.abs(v)) * 3.6)
        raise BadFile(
            f"{raw.path}: column '{col.column}' (columns.speed_mps, declared {col.unit}): "
            f"{flagged.sum()} of {n_valid} samples are impossible (speed outside [0, {vc.speed_max_kmh:g}] km/h "
            f"or |accel| > {vc.accel_max_mps2:g} m/s2; max {worst:.0f} km/h; first at row {row}): "
            f"wrong unit or wrong column?", row=row, column=col.column,
        )
    v[flagged] = np.nan
    _check_time_scale(raw, src, t, v, period)
    counts["speed_missing"] = missing
    counts["speed_out_of_range"] = int(out_of_range.sum())
    counts["accel_spikes"] = int(spike.sum())
    if out_of_range.any() or spike.any():
        notes.append(f"removed {int(out_of_range.sum())} out-of-range speed(s) and {int(spike.sum())} "
                     f"acceleration spike(s) (|a| > {vc.accel_max_mps2:g} m/s2 in and out)")
    # a lone step beyond the limit (no return) cannot be attributed to one sample: reported only
    if int(np.isfinite(v).sum()) > 1:
        counts["accel_flags"] = steps_over(t, v, vc.accel_max_mps2)
        if counts["accel_flags"]:
            notes.append(f"{counts['accel_flags']} step(s) with |accel| > {vc.accel_max_mps2:g} m/s2 kept")
    if "lat_deg" in chans and "lon_deg" in chans:
        jumps = gps_jumps(chans, period, vc.gps_jump_m)
        counts["gps_jumps"] = len(jumps)
        if len(jumps):
            chans.set_nan("lat_deg", jumps)
            chans.set_nan("lon_deg", jumps)
            notes.append(f"removed {len(jumps)} GPS fix(es) more than {vc.gps_jump_m:g} m off the track")
    if "soc" in chans:
        bad = np.concatenate([np.flatnonzero(np.isfinite(s) & ((s < 0) | (s > 1))) + lo
                              for lo, s in chans.blocks("soc")] or [np.zeros(0, dtype=np.int64)])
        if len(bad):
            chans.set_nan("soc", bad)
            counts["soc_out_of_range"] = len(bad)
            notes.append(f"removed {len(bad)} SoC value(s) outside [0, 100] %")
    return CleanLog(t, v, chans, period, counts, notes)


def haversine_m(lat1, lon1, lat2, lon2) -> np.ndarray:
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dp, dl = p2 - p1, np.radians(lon2 - lon1)
    h = np.sin(dp / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return 2 * EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))


def _window_ends(clean: CleanLog, m: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(t, v, integrated logged acceleration) at every m-th sample where both speed and logged
    acceleration are valid, and how many such samples; block by block over the channel, the
    integral carried across blocks (the same sums, in the same order, as over the whole file)."""
    ends: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    count, cum, last = 0, 0.0, None  # samples so far, integral at the last one, its (t, a)
    for lo, a in clean.channels.blocks("accel_mps2"):
        t, v = clean.time_s[lo:lo + len(a)], clean.speed_mps[lo:lo + len(a)]
        ok = np.isfinite(v) & np.isfinite(a)
        t, v, a = t[ok], v[ok], a[ok]
        if not len(t):
            continue
        tt, aa = (t, a) if last is None else (np.concatenate([[last[0]], t]), np.concatenate([[last[1]], a]))
        steps = 0.5 * (aa[1:] + aa[:-1]) * np.diff(tt)
        pred = np.cumsum(np.concatenate([[cum], steps]))
        pred = pred if last is None else pred[1:]
        first = (-count) % m  # the block's first sample at a multiple of m
        ends.append((t[first::m].copy(), v[first::m].copy(), pred[first::m].copy()))  # not views of the block
        count, cum, last = count + len(t), float(pred[-1]), (t[-1], a[-1])
    cat = [np.concatenate([e[k] for e in ends]) if ends else np.zeros(0) for k in range(3)]
    return cat[0], cat[1], cat[2], count


def accel_ratio(clean: CleanLog, window_s: float = 5.0) -> float | None:
    """Least-squares ratio of the logged acceleration, integrated over 5 s windows, to the speed
    change over the same windows (1 when both units are right). Integrating first keeps it true for
    fast manoeuvres and any sample rate, where comparing derivatives would not."""
    m = max(1, int(round(window_s / clean.period_s)))
    t, v, pred, count = _window_ends(clean, m)
    if count < 10:
        return None
    # consecutive window ends (the last window ends at or before the last sample)
    whole = (t[1:] - t[:-1]) <= 1.5 * m * clean.period_s  # no drop-out inside the window
    dv, dp = v[1:][whole] - v[:-1][whole], pred[1:][whole] - pred[:-1][whole]
    den = float(np.sum(dv * dv))
    if den <= 1e-6:
        return None
    return float(np.sum(dp * dv) / den)


def consistency(path, src: SourceConfig, frames: list, logged: list[dict], clean: CleanLog | None = None) -> list[str]:
    """Speed against every reference channel the file has, over all its trips (1 s frames).

    A ratio far from 1 means a unit declared wrong (km/h given as m/s ...): the file is rejected,
    naming both columns and the likely slip. Returns notes on what was checked.
    """
    vc = src.validate
    hi, lo = 1.0 + vc.consistency_tol, 1.0 / (1.0 + vc.consistency_tol)
    spd = src.columns["speed_mps"]
    notes = []

    def fail(key: str, what: str, ratio: float) -> None:
        ref = src.columns[key]
        raise BadFile(
            f"{path}: column '{spd.column}' (columns.speed_mps, declared {spd.unit}) disagrees with "
            f"'{ref.column}' (columns.{key}, declared {ref.unit}): {what}, ratio {ratio:.3f}{ratio_hint(ratio)}; "
            f"one of the declared units is wrong", column=spd.column,
        )

    if any("distance_m" in lg for lg in logged):
        own = ref = 0.0
        for f, lg in zip(frames, logged, strict=True):
            d = lg.get("distance_m")
            if d is None or np.isnan(d[[0, -1]]).any():
                continue
            own += float(f["distance_m"].iloc[-1])
            ref += float(d[-1] - d[0])
        if ref >= vc.consistency_min_km * 1000 or own >= vc.consistency_min_km * 1000:
            r = own / ref if ref > 0 else float("inf")
            if not lo <= r <= hi:
                fail("distance_m", f"speed integrates to {own / 1000:.3f} km, the distance channel "
                                   f"advances {ref / 1000:.3f} km", r)
            notes.append(f"speed vs logged distance: ratio {r:.3f}")
    if clean is not None and "accel_mps2" in clean.channels:
        r = accel_ratio(clean)
        if r is not None:
            if not lo <= r <= hi:
                fail("accel_mps2", f"the logged acceleration integrates to {r:.3f} x the speed change", 1.0 / r)
            notes.append(f"speed vs logged acceleration: ratio {r:.3f}")
    if any("lat_deg" in lg and "lon_deg" in lg for lg in logged):
        own = ref = 0.0
        for f, lg in zip(frames, logged, strict=True):
            if "lat_deg" not in lg or "lon_deg" not in lg:
                continue
            v = f["speed_mps"].to_numpy()
            seg = haversine_m(lg["lat_deg"][:-1], lg["lon_deg"][:-1], lg["lat_deg"][1:], lg["lon_deg"][1:])
            vbar = 0.5 * (v[1:] + v[:-1])
            dt = np.diff(f["time_s"].to_numpy())
            m = np.isfinite(seg) & (vbar > 2.0)  # moving: GPS jitter at rest is not distance
            own += float(np.sum(vbar[m] * dt[m]))
            ref += float(np.sum(seg[m]))
        if ref >= vc.consistency_min_km * 1000 or own >= vc.consistency_min_km * 1000:
            r = own / ref if ref > 0 else float("inf")
            if not lo <= r <= hi:
                fail("lat_deg", f"speed integrates to {own / 1000:.3f} km while moving, the GPS track is "
                                f"{ref / 1000:.3f} km", r)
            notes.append(f"speed vs GPS track: ratio {r:.3f}")
    return notes
