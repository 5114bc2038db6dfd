"""Several processes on one tracking store at once (issue 29, items 4 and 5): a new SQLite store's
first use by six commands started together, and two sweeps into one sweep folder."""

from __future__ import annotations

import os
import sqlite3
import subprocess
from pathlib import Path

from hevems_cli import tracking
from tests.hev_zygote import HEV_FAST, PYTHON_C_FAST  # a forked `hev` (tests/hev_zygote.py)


def _start(*args, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen([*HEV_FAST, *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{cwd / 'mlflow.db'}"})


def test_six_commands_on_a_new_sqlite_store_at_once_all_succeed(tmp_path):
    """Before the fix the lock covered building the client, not MLflow's table creation at its first
    call: two of three tries failed ("table ... already exists", "dimension_attributes")."""
    procs = [_start("simulate", "plots=false", f"hydra.run.dir=run{i}", cwd=tmp_path) for i in range(6)]
    results = [(p, *p.communicate(timeout=600)) for p in procs]
    failed = [f"rc {p.returncode}: {_error(err)}" for p, _out, err in results if p.returncode]
    assert not failed, failed
    mc = tracking.client(f"sqlite:///{tmp_path / 'mlflow.db'}")
    runs = mc.search_runs([tracking.experiment_id(mc, "hev-simulate")])
    assert sorted(r.info.status for r in runs) == ["FINISHED"] * 6


FIRST_USE = """
import sys, time
from pathlib import Path
import mlflow.store.tracking.sqlalchemy_store  # imported before the start signal: only the store's first use races
from hevems_cli import tracking
folder, i = Path(sys.argv[1]), sys.argv[2]
(folder / f"ready{i}").touch()
while i != "0" and not (folder / "go").exists():
    time.sleep(0.005)
mc = tracking.client(f"sqlite:///{folder / 'mlflow.db'}")
run = mc.create_run(tracking.experiment_id(mc, "race"))
mc.set_terminated(run.info.run_id, "FINISHED")
"""


def _error(stderr: str) -> str:
    return next((ln for ln in reversed(stderr.splitlines()) if "Error" in ln), stderr[-300:])


def _migrating(db: Path) -> bool:
    """MLflow has stamped a schema version but not finished (no default experiment yet)."""
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.05)
        try:
            return bool(con.execute("SELECT count(*) FROM alembic_version").fetchone()[0])
        finally:
            con.close()
    except sqlite3.Error:
        return False


# once, not repeated: the others are released at the moment the migration has stamped its version
# (the race's window, found by polling), so the race is met on every run, not by chance
def test_five_processes_opening_a_sqlite_store_while_a_sixth_migrates_it_all_succeed(tmp_path):
    """The race as it happens: one process creates the store; the others start while MLflow's
    migrations run (their schema version already stamped, the tables not all there). Before the
    fix they took that stamp for a finished store, skipped the lock and migrated it again."""
    import time

    procs = [subprocess.Popen([*PYTHON_C_FAST, FIRST_USE, str(tmp_path), str(i)], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for i in range(1, 6)]
    deadline = time.monotonic() + 300
    while not all((tmp_path / f"ready{i}").exists() for i in range(1, 6)) and time.monotonic() < deadline:
        time.sleep(0.05)
    procs.append(subprocess.Popen([*PYTHON_C_FAST, FIRST_USE, str(tmp_path), "0"], stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True))
    while not _migrating(tmp_path / "mlflow.db") and procs[-1].poll() is None and time.monotonic() < deadline:
        time.sleep(0.002)
    (tmp_path / "go").touch()
    results = [(p, *p.communicate(timeout=300)) for p in procs]
    failed = [f"rc {p.returncode}: {_error(err)}" for p, _out, err in results if p.returncode]
    assert not failed, failed
    mc = tracking.client(f"sqlite:///{tmp_path / 'mlflow.db'}")
    runs = mc.search_runs([tracking.experiment_id(mc, "race")])
    assert sorted(r.info.status for r in runs) == ["FINISHED"] * 6


# --- two sweeps into one sweep folder (item 5) ---------------------------------------------------

def test_a_second_sweep_into_a_folder_where_one_runs_is_refused_in_one_line(workdir):
    """The folder's lock is held here as a running sweep's launcher holds it; the second sweep is
    refused before it makes a parent run or a job folder; once the first has ended, a sweep into
    the same folder runs (`hev reproduce` re-runs pending jobs there)."""
    from hevems_cli.tracking.sweep import claim_sweep_dir

    sweep = workdir / "sweep"
    lock, holder = claim_sweep_dir(sweep)
    assert lock is not None and holder is None
    args = ["simulate", "-m", "cycle=udds,hwfet", "plots=false", f"hydra.sweep.dir={sweep}"]
    try:
        res = subprocess.run([*HEV_FAST, *args], cwd=workdir, capture_output=True,
                             text=True, timeout=600)
        assert claim_sweep_dir(sweep) == (None, f"pid {os.getpid()}")
    finally:
        lock.close()
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2 and len(lines) == 1, res.stderr
    assert lines[0].startswith("hev simulate: error: hydra.sweep.dir=") and "another sweep is running" in lines[0]
    assert not list(sweep.glob("*/.hydra")) and not (sweep / ".mlflow_parent_run").exists()
    res = subprocess.run([*HEV_FAST, *args], cwd=workdir, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    mc = tracking.client()
    runs = mc.search_runs([tracking.experiment_id(mc, "hev-simulate")])
    assert sorted(r.info.status for r in runs) == ["FINISHED"] * 3  # one parent, two jobs; nothing RUNNING
