"""`hev experiment fleet` end to end on a catalog of two tiny shipped trips (81 s, 83 s; coarse
grids, baselines only: the empty store holds no train run): one `hev eval` sweep, fleet.json/md/png,
DP's Eq. 10 cost <= every method's on every trip, and a second run evaluates nothing (resume)."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

from hevems_cli.paths import DATA_DIR
from tests.inprocess import run_hev

TRIPS = ["cmap_4033363_3_20070823T071939", "cmap_4111928_1_20070521T185157"]
FAST = ["eval.dp.soc_step=0.002", "eval.dp.pe_step_w=1000", "eval.dp.progress=false", "eval.curve_min_points=5",
        "sdp.soc_step=0.01", "sdp.pe_step_w=2000", "sdp.tol_g=0.5", "sdp.progress=false", "tracking.enabled=false"]


def _tiny_catalog(root):
    src = DATA_DIR / "catalog"
    (root / "trips").mkdir(parents=True)
    cat = pd.read_parquet(src / "catalog.parquet")
    cat[cat["trip_id"].isin(TRIPS)].to_parquet(root / "catalog.parquet", index=False)
    for t in TRIPS:
        shutil.copyfile(src / "trips" / f"{t}.parquet", root / "trips" / f"{t}.parquet")
    return root


@pytest.mark.slow
def test_fleet_over_a_tiny_catalog(workdir):
    cat = _tiny_catalog(workdir / "cat")
    args = ["experiment", "fleet", "--catalog", str(cat), "--out", "fleet", "--launcher", "basic", *FAST,
            f"driver.trips=[{','.join(TRIPS)}]", f"driver.catalog_dir={cat}"]
    res = run_hev(*args, cwd=workdir)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "fleet: 2 of 2 trips to evaluate" in res.stdout and "fleet: 2/2 trips (0 failed)" in res.stdout
    doc = json.loads((workdir / "fleet" / "fleet.json").read_text())
    assert set(doc["per_trip"]) == set(TRIPS) and not doc["failed"]
    assert list(doc["table"]) == ["dp", "rule", "ecms", "sdp"] and doc["losses"] == []
    for rows in doc["per_trip"].values():
        assert all(r["cost_ratio"] >= 1.0 - 1e-6 for r in rows.values())  # DP is optimal for Eq. 10
        assert rows["sdp"]["seen"]  # its driver model was made of these very trips
    assert doc["table"]["sdp"]["trips_seen"] == 2 and doc["cost"]["steps"] == 81 + 83
    md = (workdir / "fleet" / "fleet.md").read_text()
    assert "| ecms | 2 | 2 |" in md and "No learned policy was evaluated" in md
    assert (workdir / "fleet" / "fleet.png").read_bytes()[:4] == b"\x89PNG"
    again = run_hev(*args, cwd=workdir)
    assert again.returncode == 0 and "fleet: 0 of 2 trips to evaluate (2 done before)" in again.stdout
