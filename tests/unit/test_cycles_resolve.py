"""`hevems_cli.cycles.resolve_cycle`: the one way a cycle is found by name, in its documented order;
and the catalog reader no longer imports cycles back."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from hevems_cli.catalog import named_trips, read_catalog
from hevems_cli.cycles import Cycle, load_trip, resolve_cycle, standard_names
from hevems_cli.errors import InputError
from hevems_cli.paths import REPO_ROOT

SHIPPED = "data/catalog"


def test_a_standard_name_is_the_shipped_cycle():
    cyc = resolve_cycle("udds", SHIPPED)
    ref = pd.read_csv(REPO_ROOT / "data" / "cycles" / "standard" / "udds.csv", comment="#")
    assert cyc.name == "udds" and len(cyc.time_s) == len(ref)


def test_a_named_trip_is_its_catalog_trip_under_its_own_name():
    tid = named_trips()["cycle1"]["trip_id"]
    cyc, trip = resolve_cycle("cycle1", SHIPPED), load_trip(SHIPPED, tid)
    assert cyc.name == "cycle1"
    np.testing.assert_array_equal(cyc.speed_mps, trip.speed_mps)


def test_named_trips_reads_each_version_of_the_cycle_files_and_hands_out_copies(tmp_path, monkeypatch):
    import hevems_cli.catalog as catalog

    (tmp_path / "cycle").mkdir()
    (tmp_path / "cycle" / "udds.yaml").write_text("name: udds\nkind: standard\n")
    named = tmp_path / "cycle" / "mine.yaml"
    named.write_text("name: mine\nkind: catalog\ntrip_id: trip_a\n")
    monkeypatch.setattr(catalog, "CONF_DIR", tmp_path)
    first = catalog.named_trips()
    assert first == {"mine": {"name": "mine", "kind": "catalog", "trip_id": "trip_a"}}
    first["mine"]["trip_id"] = "changed by the caller"
    assert catalog.named_trips()["mine"]["trip_id"] == "trip_a"
    named.write_text("name: mine\nkind: catalog\ntrip_id: trip_bb\n")  # an edited file is read again
    assert catalog.named_trips()["mine"]["trip_id"] == "trip_bb"
    (tmp_path / "cycle" / "other.yaml").write_text("name: other\nkind: catalog\ntrip_id: trip_c\n")
    assert set(catalog.named_trips()) == {"mine", "other"}


def test_a_trip_id_is_that_trip():
    tid = str(read_catalog(SHIPPED)["trip_id"].iloc[0])
    cyc = resolve_cycle(tid, SHIPPED)
    assert cyc.name == tid and cyc.source.endswith(f"trips/{tid}.parquet")


def test_a_file_path_comes_last(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    pd.DataFrame({"time_s": [0.0, 1.0, 2.0], "speed_kmh": [0.0, 36.0, 72.0]}).to_csv("mine.csv", index=False)
    cyc = resolve_cycle("mine.csv", SHIPPED)
    np.testing.assert_allclose(cyc.speed_mps, [0.0, 10.0, 20.0])
    # a file named like a standard cycle does not shadow the standard cycle
    pd.DataFrame({"time_s": [0.0, 1.0], "speed_mps": [0.0, 1.0]}).to_csv("udds", index=False)
    assert len(resolve_cycle("udds", SHIPPED).time_s) == len(Cycle.standard("udds").time_s)


def test_an_unknown_name_is_one_line_listing_what_exists():
    with pytest.raises(InputError) as err:
        resolve_cycle("no_such_cycle", SHIPPED)
    msg = str(err.value)
    assert "\n" not in msg and "cycle1" in msg and all(n in msg for n in standard_names())


def test_the_catalog_reader_does_not_import_cycles():
    code = "import sys, hevems_cli.catalog; print('hevems_cli.cycles' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={"PYTHONPATH": str(REPO_ROOT)})
    assert out.stdout.strip() == "False"
