"""Ingest integrity (issue 12): unique trip ids, one ingest at a time per folder, corrupt catalog
files as one-line errors with a rebuild, trip ids that are names only, all-NaN speed quarantined,
';'-separated CSVs with decimal commas, output file modes."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time

import pandas as pd
import pytest
from omegaconf import OmegaConf
from omegaconf.errors import ValidationError

from hevems_cli.catalog import CATALOG, MANIFEST, load_trip_frame, read_catalog
from hevems_cli.configs.common import CycleConfig
from hevems_cli.configs.ingest import SourceConfig
from hevems_cli.cycles import load_cycle, load_trip
from hevems_cli.errors import InputError
from hevems_cli.ingest.batch import ingest_direct, load_source
from hevems_cli.ingest.readers import check_source
from hevems_cli.ingest.store import locked, rebuild_catalog
from hevems_cli.io import atomic_write, write_json_atomic
from hevems_cli.paths import DATA_DIR, REPO_ROOT

DAY_FILE = DATA_DIR / "realworld" / "cmap" / "4115957_1" / "2007-04-09.csv"
TRIP_START = "20070409T074723"  # the first trip of that day


def day_rows(n: int) -> pd.DataFrame:
    """The first n rows of a real CMAP day file (1 Hz): the first trip, cut short."""
    return pd.read_csv(DAY_FILE, nrows=n)


def write_day(folder, df: pd.DataFrame, **csv) -> object:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "2007-04-09.csv"
    df.to_csv(path, index=False, **csv)
    return path


def one_line(exc) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


# --- trip ids ------------------------------------------------------------------------------------
def test_two_files_with_one_trip_id_keep_both_trips_under_distinct_stable_ids(tmp_path):
    # 'veh 1' and 'veh-1' both become vehicle 'veh-1': same start, so the same base id
    logs = tmp_path / "logs"
    write_day(logs / "veh 1", day_rows(1000))
    write_day(logs / "veh-1", day_rows(2000))
    first = ingest_direct("cmap", logs, tmp_path / "cat", tmp_path / "run")
    cat = read_catalog(tmp_path / "cat")
    assert first["trips"] == first["trips_written"] == 2
    assert cat["trip_id"].is_unique and len(cat) == 2
    assert all(t.startswith(f"cmap_veh-1_{TRIP_START}") for t in cat["trip_id"])
    # each id loads its own file's trip: the longer source gives the longer trip
    for r in cat.itertuples():
        frame = load_trip_frame(tmp_path / "cat", r.trip_id)
        assert frame.attrs["source_file"] == r.source_file
        assert len(frame) == r.samples
    by_src = cat.set_index(cat["source_file"].str.extract(r"/(veh[ -]1)/")[0])
    assert by_src.loc["veh-1", "duration_s"] > by_src.loc["veh 1", "duration_s"]
    assert {p.stem for p in (tmp_path / "cat" / "trips").glob("*.parquet")} == set(cat["trip_id"])
    again = ingest_direct("cmap", logs, tmp_path / "cat", tmp_path / "run2")
    assert again["trips_written"] == 0 and again["catalog_files_written"] == 0
    assert sorted(read_catalog(tmp_path / "cat")["trip_id"]) == sorted(cat["trip_id"])


# --- one ingest at a time --------------------------------------------------------------------------
def _ingest_cmd(logs, out, run, **opts) -> list[str]:
    code = ("import sys; from hevems_cli.ingest.batch import ingest_direct\n"
            "from hevems_cli.errors import HevError\n"
            f"try: ingest_direct('cmap', {str(logs)!r}, {str(out)!r}, {str(run)!r}, **{opts!r})\n"
            "except HevError as e: print(f'error: {e}', file=sys.stderr); sys.exit(2)\n")
    return [sys.executable, "-c", code]


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(REPO_ROOT), "HEV_NO_PROGRESS": "1"}


def test_an_ingest_into_a_locked_folder_waits_or_refuses_in_one_line(tmp_path):
    logs = tmp_path / "logs"
    write_day(logs / "A_1", day_rows(1000))
    out = tmp_path / "cat"
    with locked(out):
        refused = subprocess.run(_ingest_cmd(logs, out, tmp_path / "r0", wait_for_lock=False), env=_env(),
                                 capture_output=True, text=True, timeout=120)
        assert refused.returncode == 2
        err = refused.stderr.strip()
        assert "\n" not in err and "being written by another ingest" in err and str(out) in err
        waiting = subprocess.Popen(_ingest_cmd(logs, out, tmp_path / "r1"), env=_env(), stderr=subprocess.PIPE,
                                   stdout=subprocess.DEVNULL, text=True)
        line = waiting.stderr.readline()  # said before it blocks
        assert "waiting" in line and str(out) in line
        time.sleep(1.0)
        assert waiting.poll() is None and not (out / CATALOG).exists()
    waiting.communicate(timeout=120)  # reads and closes its stderr
    assert waiting.returncode == 0
    assert len(read_catalog(out)) == 1


def test_two_concurrent_ingests_into_one_folder_keep_every_entry(tmp_path):
    out = tmp_path / "cat"
    procs, expected = [], set()
    for k in range(2):
        logs = tmp_path / f"logs{k}"
        for j in range(3):
            write_day(logs / f"V{k}{j}_1", day_rows(1000 + 100 * j))
            expected.add(f"V{k}{j}_1")
        procs.append(subprocess.Popen(_ingest_cmd(logs, out, tmp_path / f"run{k}"), env=_env(),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
    assert [p.wait(timeout=180) for p in procs] == [0, 0]
    cat = read_catalog(out)
    assert set(cat["vehicle_id"]) == expected and len(cat) == 6
    manifest = json.loads((out / MANIFEST).read_text())
    assert len(manifest) == 6


# --- corrupt catalog files -----------------------------------------------------------------------
@pytest.fixture
def small_catalog(tmp_path):
    logs = tmp_path / "logs"
    write_day(logs / "A_1", day_rows(1000))
    write_day(logs / "B_1", day_rows(1500))
    ingest_direct("cmap", logs, tmp_path / "cat", tmp_path / "run")
    return logs, tmp_path / "cat"


@pytest.mark.parametrize("name", [CATALOG, MANIFEST])
def test_a_corrupt_catalog_file_is_one_line_and_a_rebuild_restores_the_catalog(small_catalog, tmp_path, name):
    logs, cat_dir = small_catalog
    before = read_catalog(cat_dir).sort_values("trip_id").reset_index(drop=True)
    (cat_dir / name).write_bytes(b"\x00garbage{")
    with pytest.raises(InputError) as err:
        ingest_direct("cmap", logs, cat_dir, tmp_path / "r1")
    msg = one_line(err)
    assert name in msg and "rebuild_catalog=true" in msg
    s = ingest_direct("cmap", logs, cat_dir, tmp_path / "r2", rebuild_catalog=True)
    assert s["trips_written"] == 0  # the trips were fine: not rewritten
    after = read_catalog(cat_dir).sort_values("trip_id").reset_index(drop=True)
    pd.testing.assert_frame_equal(after, before, check_dtype=False)
    assert json.loads((cat_dir / MANIFEST).read_text()).keys() == {r for r in before["source_file"]}


def test_the_trip_files_alone_give_back_the_catalog(small_catalog):
    _, cat_dir = small_catalog
    before = read_catalog(cat_dir).sort_values("trip_id").reset_index(drop=True)
    rebuilt, bad = rebuild_catalog(cat_dir)
    assert bad == []
    pd.testing.assert_frame_equal(rebuilt.sort_values("trip_id").reset_index(drop=True), before, check_dtype=False)


def test_reading_a_corrupt_catalog_is_one_line(small_catalog):
    _, cat_dir = small_catalog
    (cat_dir / CATALOG).write_bytes(b"PAR1 not really")
    with pytest.raises(InputError) as err:
        read_catalog(cat_dir)
    assert CATALOG in one_line(err)


def test_a_corrupt_trip_file_read_by_a_stage_is_one_line_naming_it(small_catalog):
    _, cat_dir = small_catalog
    tid = sorted(read_catalog(cat_dir)["trip_id"])[0]
    path = cat_dir / "trips" / f"{tid}.parquet"
    path.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    for load in (lambda: load_trip(cat_dir, tid), lambda: load_trip_frame(cat_dir, tid),
                 lambda: load_cycle(CycleConfig(name="x", kind="catalog", trip_id=tid, catalog_dir=str(cat_dir)))):
        with pytest.raises(InputError) as err:
            load()
        assert str(path) in one_line(err)


# --- trip ids are names --------------------------------------------------------------------------
@pytest.mark.parametrize("how", ["absolute", "dotdot", "slash"])
def test_a_trip_id_cannot_reach_a_file_outside_the_catalog(small_catalog, tmp_path, how):
    _, cat_dir = small_catalog
    outside = tmp_path / "elsewhere" / "secret.parquet"
    outside.parent.mkdir()
    pd.DataFrame({"time_s": [0.0, 1.0, 2.0], "speed_mps": [0.0, 1.0, 2.0]}).to_parquet(outside)
    tid = {"absolute": str(outside.with_suffix("")), "dotdot": "../../elsewhere/secret",
           "slash": "sub/secret"}[how]
    with pytest.raises(InputError) as err:
        load_cycle(CycleConfig(name="x", kind="catalog", trip_id=tid, catalog_dir=str(cat_dir)))
    assert "not a trip id" in one_line(err)


# --- speed --------------------------------------------------------------------------------------
def test_a_file_without_any_speed_value_is_quarantined(tmp_path):
    logs = tmp_path / "logs"
    df = day_rows(1000)
    df["speed_mph"] = float("nan")
    write_day(logs / "A_1", df)
    s = ingest_direct("cmap", logs, tmp_path / "cat", tmp_path / "run")
    assert s["files_rejected"] == 1 and s["files_ok"] == 0
    (q,) = json.loads((tmp_path / "cat" / "quarantine.json").read_text())
    assert "speed_mph" in q["reason"] and "no speed values" in q["reason"]


# --- European CSV -------------------------------------------------------------------------------
def _catalog_values(cat_dir) -> pd.DataFrame:
    cat = read_catalog(cat_dir)
    return cat.drop(columns=["source_file", "source_sha256", "config_sha256"]).sort_values("trip_id")


def test_semicolon_csv_with_decimal_commas_ingests_like_the_plain_csv(tmp_path):
    df = day_rows(2000)
    write_day(tmp_path / "plain" / "A_1", df)
    write_day(tmp_path / "euro" / "A_1", df, sep=";", decimal=",")
    assert "," in (tmp_path / "euro" / "A_1" / "2007-04-09.csv").read_text().splitlines()[50]
    a = ingest_direct("cmap", tmp_path / "plain", tmp_path / "cat_a", tmp_path / "ra")
    b = ingest_direct("cmap", tmp_path / "euro", tmp_path / "cat_b", tmp_path / "rb")
    assert a["files_ok"] == b["files_ok"] == 1 and b["trips"] == a["trips"] >= 1
    pd.testing.assert_frame_equal(_catalog_values(tmp_path / "cat_b"), _catalog_values(tmp_path / "cat_a"))


def test_csv_format_options_and_their_messages(tmp_path):
    df = day_rows(1000)
    euro = write_day(tmp_path / "euro" / "A_1", df, sep=";", decimal=",")
    src = load_source("cmap")
    src.csv_separator = "comma"
    s = ingest_direct(src, euro, tmp_path / "c1", tmp_path / "r1")
    (q,) = json.loads((tmp_path / "c1" / "quarantine.json").read_text())
    assert s["files_rejected"] == 1 and "looks ';'-separated" in q["reason"]
    src = load_source("cmap")
    src.csv_separator, src.csv_decimal = "semicolon", "comma"
    assert ingest_direct(src, euro, tmp_path / "c2", tmp_path / "r2")["files_ok"] == 1
    both = tmp_path / "both" / "A_1" / "2007-04-09.csv"
    both.parent.mkdir(parents=True)
    both.write_text("timestamp,cycle_sec;speed_mph,accel_meters_ps\n" + euro.read_text().split("\n", 1)[1])
    ingest_direct("cmap", both, tmp_path / "c3", tmp_path / "r3")
    (q,) = json.loads((tmp_path / "c3" / "quarantine.json").read_text())
    assert "cannot tell the CSV separator" in q["reason"] and "csv_separator" in q["reason"]


def test_config_choices_are_closed(tmp_path):
    with pytest.raises(ValidationError, match="csv_separator"):
        OmegaConf.merge(OmegaConf.structured(SourceConfig), {"csv_separator": "pipe"})
    src = load_source("cmap")
    src.vehicle_id_from = "plate"
    with pytest.raises(InputError, match="vehicle_id_from: 'plate' is not one of dir, stem, stem_prefix, fixed"):
        check_source(src)


# --- file modes ---------------------------------------------------------------------------------
@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_atomic_outputs_get_the_mode_a_plain_open_gives(tmp_path, umask):
    old = os.umask(umask)
    try:
        plain = tmp_path / "plain.txt"
        with open(plain, "w") as f:
            f.write("x")
        atomic_write(tmp_path / "a.txt", lambda p: p.write_text("x"))
        write_json_atomic(tmp_path / "b.json", {"x": 1})
    finally:
        os.umask(old)
    want = plain.stat().st_mode & 0o777
    assert want == 0o666 & ~umask
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == want
    assert (tmp_path / "b.json").stat().st_mode & 0o777 == want


def test_a_copied_trip_keeps_its_id_and_the_copy_gets_another(tmp_path):
    """The same log under two names (a copy): two trips, neither overwritten."""
    logs = tmp_path / "logs"
    write_day(logs / "A_1", day_rows(1000))
    shutil.copytree(logs / "A_1", logs / "A_1 copy")
    (logs / "A_1 copy").rename(logs / "A+1")  # vehicle 'A-1' vs 'A_1': distinct already
    shutil.copytree(logs / "A_1", logs / "sub" / "A_1")  # same vehicle folder name elsewhere
    ingest_direct("cmap", logs, tmp_path / "cat", tmp_path / "run")
    cat = read_catalog(tmp_path / "cat")
    assert cat["trip_id"].is_unique and len(cat) == 3
    base = f"cmap_A_1_{TRIP_START}"
    assert base in set(cat["trip_id"])  # the first file (sorted paths) keeps the plain id
