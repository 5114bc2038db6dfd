"""Shared fixtures and the test tiers.

Tiers: a test's folder is its tier, `tests/unit/` (fast, in-process: `make test-fast`) or
`tests/integration/` (end-to-end stages, subprocesses, training, the wheel, the docs check); the
folder's marker (`unit` / `integration`, registered in pyproject.toml) is added to every test in
it, so `-m unit` and `-m integration` select the same tests as the folders.

Fixtures: `workdir` (an isolated working directory with its own MLflow store, copied from
`empty_store` unless the test is marked `new_store`), `pt` (the default
powertrain), `udds` (its UDDS steps) and the `ingest_` helpers. The suite runs under pytest-xdist
(`-n auto`): a test that writes anything uses `workdir` or `tmp_path`, never the checkout.

Start-up: on a cold numba cache the controller compiles the kernels once before the workers start
(`pytest_sessionstart`, tests/numba_warmup.py); each integration worker forks the `hev` processes
its tests start through `HEV_FAST` from a zygote (tests/integration/conftest.py, tests/hev_zygote.py).
"""

from __future__ import annotations

import gc
import os
import shutil
from pathlib import Path

import pytest

os.environ.setdefault("HEV_NO_PROGRESS", "1")

TESTS = Path(__file__).resolve().parent

TIERS = ("unit", "integration")

# files whose tests take 40-105 s each on 2 cores (pytest --durations): with the `slow` ones they
# are handed out first, so that no worker is left running one of them at the end while the other
# idles (-n logical: xdist gives each worker its next test as it finishes one, in this order;
# --dist loadgroup hands out the xdist_group files, several tests each, before single tests)
LONG_FIRST = ("test_pipeline_smoke.py", "test_agents_training.py", "test_sweep_signals.py",
              "test_store_concurrency.py", "test_docs.py", "test_launchers.py", "test_kill_resume.py")


def pytest_sessionstart(session):
    """On a cold numba cache (a fresh clone, an edited kernel), the controller of an xdist run fills
    it on every core before its workers start (tests/numba_warmup.py: otherwise each worker and
    each `hev` process a test starts compiles the same kernels again)."""
    config = session.config
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    from tests.numba_warmup import warm_up

    reporter = config.pluginmanager.get_plugin("terminalreporter")
    warm_up(log=reporter.write_line if reporter is not None else print)


@pytest.hookimpl(wrapper=True)
def pytest_collection(session):
    """The cyclic collector is off while a worker collects, and the collected test modules and what
    they imported (torch, pandas, MLflow...) are then frozen out of its sight, as `hev` does around
    its start-up (hevems_cli/gc_start.py).

    Off: importing the test modules builds a heap of about a million objects that lives to the end,
    and the collector scanned it eight times on the way (measured: 1.8-2.0 CPU-s of each worker's
    collection, `gc.callbacks`). Frozen: else every full collection of a worker scans that heap
    again (measured in a heap of 420,000 objects: the collector took 26 ms of a 127 ms Hydra
    composition, 6 ms with the heap frozen). The collection's own cyclic garbage is freed first."""
    from hevems_cli import gc_start

    gc_start.pause()
    try:
        return (yield)
    finally:
        gc.collect()
        gc.freeze()
        gc_start.resume()


def _long(item) -> bool:
    return Path(item.path).name in LONG_FIRST or item.get_closest_marker("slow") is not None


def pytest_collection_modifyitems(config, items):
    """Mark each test with the tier of its folder (tests/unit/... -> `unit`); the long tests first
    (a stable sort: the order within each part is pytest's)."""
    for item in items:
        try:
            top = Path(item.path).resolve().relative_to(TESTS).parts[0]
        except ValueError:  # collected from outside tests/
            continue
        if top in TIERS:
            item.add_marker(getattr(pytest.mark, top))
    items.sort(key=lambda item: not _long(item))

@pytest.fixture(scope="session")
def empty_store(tmp_path_factory) -> Path:
    """An empty MLflow SQLite store, its schema created by MLflow itself (as the first stage that
    tracks into a new store does), once per pytest process: MLflow's schema migrations cost about
    2 s of CPU per new store, in every `hev` process that meets one (measured: opening an existing
    store 1.9 s, a new one 3.7 s, in a fresh process)."""
    from hevems_cli.tracking import client

    db = tmp_path_factory.mktemp("empty_store") / "mlflow.db"
    client(f"sqlite:///{db}").search_experiments()
    return db


@pytest.fixture
def workdir(request, tmp_path, monkeypatch):
    """cwd = tmp_path, MLflow store = tmp_path/mlflow.db; yields tmp_path. The store is a copy of
    `empty_store` (the same tables an MLflow-created store starts with; experiments and their
    ./mlartifacts are made by the stages, from their own working directory), except for a test
    marked `new_store`, which checks what happens where no store exists yet (its creation, the
    lock around it, that nothing created it)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    if request.node.get_closest_marker("new_store") is None:
        shutil.copyfile(request.getfixturevalue("empty_store"), tmp_path / "mlflow.db")
    return tmp_path

@pytest.fixture(scope="module")
def pt():
    """The default powertrain (VehicleConfig()); a module may override it with its own vehicle."""
    from hevems_cli.configs.common import VehicleConfig
    from hevems_cli.model.build import build_powertrain

    return build_powertrain(VehicleConfig())

@pytest.fixture(scope="module")
def udds(pt):
    """The UDDS steps of `pt`."""
    from hevems_cli.cycles import Cycle
    from hevems_cli.model.api import prepare_steps

    return prepare_steps(pt, Cycle.standard("udds"))

# --- hev ingest helpers (prefixed ingest_) -----------------------------------------------------
INGEST_BASE_FILE = "data/realworld/cmap/4115957_1/2007-04-09.csv"
INGEST_BASE_TRIP = "cmap_4115957_1_20070409T185216"  # 377 s, 6.8 km, no drop-outs

@pytest.fixture(scope="session")
def ingest_cmap_trip():
    """A real CMAP trip (1 Hz Cycle) cut from its raw day file by the ingest code itself."""
    from hevems_cli.cycles import Cycle
    from hevems_cli.ingest.batch import load_source
    from hevems_cli.ingest.process import process_file
    from hevems_cli.paths import REPO_ROOT

    res = process_file(Path(REPO_ROOT / INGEST_BASE_FILE), load_source("cmap"), "fastexcel",
                       {"file": INGEST_BASE_FILE, "sha256": "-", "config_sha256": "-"})
    trip = next(t for t in res.trips if t.trip_id == INGEST_BASE_TRIP)
    return Cycle(trip.trip_id, trip.frame["time_s"].to_numpy(), trip.frame["speed_mps"].to_numpy(),
                 metadata=trip.metadata)

@pytest.fixture(scope="session")
def ingest_base_log(ingest_cmap_trip):
    """A clean synthetic 10 Hz CAN/GPS log (logger headers and units) following that trip."""
    import datetime as dt

    from hevems_cli.ingest.synthetic import make_log

    return make_log(ingest_cmap_trip, dt.datetime(2007, 4, 9, 18, 52, 16), seed=0)
