"""The catalog shipped in data/catalog: current with the shipped logs, cycle1/cycle2 usable anywhere."""

from __future__ import annotations

import hashlib
import json

import pytest

from hevems_cli.catalog import list_trips, load_trip_frame, named_trips
from hevems_cli.configs.common import VehicleConfig
from hevems_cli.cycles import resolve_cycle
from hevems_cli.ingest.batch import load_source
from hevems_cli.ingest.files import config_sha256
from hevems_cli.model.api import prepare_steps
from hevems_cli.model.build import build_powertrain
from hevems_cli.paths import DATA_DIR, REPO_ROOT

CATALOG = DATA_DIR / "catalog"


def test_manifest_is_current_so_a_rerun_writes_nothing():
    manifest = json.loads((CATALOG / "manifest.json").read_text())
    for name in ("cmap", "can10hz"):
        src = load_source(name)
        files = [f for pat in src.patterns for f in (REPO_ROOT / src.input).rglob(pat)]
        assert files
        for f in files:
            e = manifest[f.relative_to(REPO_ROOT).as_posix()]
            assert e["sha256"] == hashlib.sha256(f.read_bytes()).hexdigest(), f
            assert e["config_sha256"] == config_sha256(src), f
            assert e["status"] == "ok", e
    assert json.loads((CATALOG / "quarantine.json").read_text()) == []


@pytest.mark.parametrize("name", ["cycle1", "cycle2"])
def test_named_cycles_load_from_any_directory_and_are_feasible(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cyc = resolve_cycle(name)
    assert cyc.name == name
    assert 300 <= cyc.duration_s <= 2000
    assert cyc.metadata["source"] == "cmap"
    prepare_steps(build_powertrain(VehicleConfig()), cyc)  # raises InfeasibleCycleError if not


def test_cycle1_and_cycle2_are_different_vehicles():
    a, b = resolve_cycle("cycle1"), resolve_cycle("cycle2")
    assert a.metadata["vehicle_id"] != b.metadata["vehicle_id"]
    assert set(named_trips()) >= {"cycle1", "cycle2"}


def test_synthetic_samples_carry_the_powertrain_channels():
    rows = [r for r in list_trips(CATALOG) if r["kind"] == "trip:can10hz"]
    assert len(rows) >= 3
    df = load_trip_frame(CATALOG, rows[0]["name"])
    for col in ("p_engine_w", "p_battery_w", "soc", "mg1_torque_nm", "mg2_speed_radps", "lat_deg"):
        assert col in df.columns and df[col].notna().all(), col
    assert df.attrs["vehicle_id"].startswith("SYN")
    readme = (DATA_DIR / "raw" / "can10hz_sample" / "README.md").read_text()
    assert "SYNTHETIC" in readme
    for f in (DATA_DIR / "raw" / "can10hz_sample").glob("*.xlsx"):
        assert f.stat().st_size < 700_000
