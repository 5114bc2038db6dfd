"""The genuine CMAP logs: segmentation against the survey's trips.csv, catalog, idempotence."""

from __future__ import annotations

import hashlib
import shutil

import ingest_groundtruth as groundtruth
import numpy as np
import pandas as pd
import pytest

from hevems_cli.catalog import list_trips, load_trip_frame
from hevems_cli.configs.common import CycleConfig
from hevems_cli.cycles import load_cycle, load_trip
from hevems_cli.ingest.batch import ingest_direct, load_source
from hevems_cli.paths import DATA_DIR

# one xdist worker runs this file: its module fixture is built once (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("ingest_cmap")

CMAP = DATA_DIR / "realworld" / "cmap"


@pytest.fixture(scope="module")
def cmap_catalog(tmp_path_factory):
    root = tmp_path_factory.mktemp("cmap")
    summary = ingest_direct("cmap", CMAP, root / "catalog", root / "run")
    return root / "catalog", summary


def _stats(folder):
    return {p.relative_to(folder).as_posix(): (p.stat().st_mtime_ns, p.stat().st_ino, p.stat().st_size)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_segmentation_matches_the_survey_trip_table(cmap_catalog):
    cat_dir, _ = cmap_catalog
    m = groundtruth.match(pd.read_parquet(cat_dir / "catalog.parquet"), groundtruth.load_truth(CMAP))
    s = groundtruth.summary(m)
    print(f"\nCMAP segmentation vs trips.csv: {s}")
    # the bar: most survey trips found, and most of those within a few percent of distance
    assert s["matched"] >= 0.8 * s["survey_trips"]
    assert s["within_2pct"] >= 0.9 * s["matched"]
    # a survey trip we miss must be one our short-trip rule drops (never a long trip split in two)
    missed = m[~m["matched"]]
    unexplained = missed[(missed["truth_s"] >= 60) & (missed["truth_km"] >= 0.1) & missed["trip_id"].isna()]
    assert unexplained.empty, unexplained


def test_summary_counts_add_up(cmap_catalog):
    cat_dir, s = cmap_catalog
    raw_rows = sum(len(pd.read_csv(f)) for f in CMAP.glob("*/20*.csv"))
    cat = pd.read_parquet(cat_dir / "catalog.parquet")
    assert s["files_in"] == s["files_ok"] == len(list(CMAP.glob("*/20*.csv")))
    assert s["files_rejected"] == 0
    assert s["rows_in"] == raw_rows
    assert s["trips"] == len(cat) == len(list((cat_dir / "trips").glob("*.parquet")))
    assert s["rows_out"] == int(cat["samples"].sum())


def test_catalog_rows_and_trip_metadata(cmap_catalog):
    cat_dir, _ = cmap_catalog
    cat = pd.read_parquet(cat_dir / "catalog.parquet")
    for col in ("trip_id", "vehicle_id", "start_time", "duration_s", "distance_km", "source_file", "source_sha256"):
        assert col in cat.columns
    row = cat.iloc[len(cat) // 2]
    raw = DATA_DIR.parent / row["source_file"]
    assert row["source_sha256"] == hashlib.sha256(raw.read_bytes()).hexdigest()
    assert row["vehicle_id"] == raw.parent.name
    cyc = load_trip(cat_dir, row["trip_id"])
    assert cyc.duration_s == row["duration_s"]
    assert cyc.distance_km == pytest.approx(row["distance_km"], abs=1e-4)
    assert cyc.metadata["source_sha256"] == row["source_sha256"]
    assert float(cyc.metadata["sample_rate_hz"]) == pytest.approx(1.0)


def test_a_1hz_trip_is_the_logged_speed_in_si(cmap_catalog):
    """At 1 Hz nothing is averaged: each second of the trip is the logged mph value x 0.44704."""
    cat_dir, _ = cmap_catalog
    cat = pd.read_parquet(cat_dir / "catalog.parquet")
    row = cat[cat["repairs"] == 0].iloc[0]
    raw = pd.read_csv(DATA_DIR.parent / row["source_file"], parse_dates=["timestamp"])
    start = pd.Timestamp(row["start_time"])
    sel = raw[(raw["timestamp"] >= start) & (raw["timestamp"] <= start + pd.Timedelta(seconds=row["duration_s"]))]
    frame = load_trip_frame(cat_dir, row["trip_id"])
    assert len(sel) == len(frame)
    assert np.allclose(frame["speed_mps"], sel["speed_mph"].to_numpy() * 0.44704)


def test_list_trips_and_cycle_kind_catalog(cmap_catalog):
    cat_dir, _ = cmap_catalog
    rows = list_trips(cat_dir)
    cat = pd.read_parquet(cat_dir / "catalog.parquet")
    assert len(rows) == len(cat)
    assert set(rows[0]) >= {"name", "samples", "duration_s", "distance_km", "max_speed_kmh", "kind"}
    tid = rows[3]["name"]
    cyc = load_cycle(CycleConfig(name="catalog", kind="catalog", trip_id=tid, catalog_dir=str(cat_dir)))
    assert cyc.name == tid and len(cyc.time_s) == rows[3]["samples"]


def test_unknown_trip_id_is_one_clear_line(cmap_catalog):
    from hevems_cli.errors import InputError

    cat_dir, _ = cmap_catalog
    tid = list_trips(cat_dir)[0]["name"]
    with pytest.raises(InputError, match="did you mean") as err:
        load_trip(cat_dir, tid[:-1] + "9")
    assert "\n" not in str(err.value)


def test_second_run_writes_nothing(cmap_catalog, tmp_path):
    cat_dir, first = cmap_catalog
    before = _stats(cat_dir)
    again = ingest_direct("cmap", CMAP, cat_dir, tmp_path / "run2")
    assert _stats(cat_dir) == before
    assert again["files_unchanged"] == again["files_in"] == first["files_in"]
    assert again["trips_written"] == 0 and again["catalog_files_written"] == 0
    for k in ("trips", "rows_in", "rows_out", "trips_dropped_short", "repairs"):
        assert again[k] == first[k], k


def test_changed_settings_reprocess_and_drop_stale_trips(tmp_path):
    one = tmp_path / "logs"
    shutil.copytree(CMAP / "4112082_1", one / "4112082_1")
    cat_dir = tmp_path / "catalog"
    first = ingest_direct("cmap", one, cat_dir, tmp_path / "r1")
    src = load_source("cmap")
    src.segment.min_duration_s = 400.0
    second = ingest_direct(src, one, cat_dir, tmp_path / "r2")
    cat = pd.read_parquet(cat_dir / "catalog.parquet")
    assert second["files_unchanged"] == 0
    assert 0 < second["trips"] < first["trips"]
    assert (cat["duration_s"] >= 400).all() and len(cat) == second["trips"]
    assert {p.stem for p in (cat_dir / "trips").glob("*.parquet")} == set(cat["trip_id"])
