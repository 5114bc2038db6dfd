"""The wheel as a user gets it (issue 13): built from this tree, installed into a fresh virtual
environment, and run from an empty folder with no checkout in sight.

No network: the wheel is built with this interpreter's setuptools (`--no-build-isolation`) and
installed with `--no-deps --no-index`; the dependencies (torch, numba, mlflow, ...) are this
environment's, seen through a `.pth` file that points at a folder of links to its site-packages
minus hevems itself, so the only hevems the fresh environment can import is the wheel's.

References are independent of the wheel: the file lists of the repository's `conf/` and `data/`,
the shipped cycles and catalog read by the checkout's code.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pandas as pd
import pytest

from hevems_cli import __version__
from hevems_cli.catalog import list_trips, named_trips
from hevems_cli.cycles import Cycle
from hevems_cli.io import sha256_file
from hevems_cli.paths import CONF_DIR, DATA_DIR

# one xdist worker runs this file: its module fixture is built once (make test: --dist loadgroup)
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("wheel")]

ROOT = Path(__file__).resolve().parents[2]
# what the build reads (pyproject.toml, setup.py, MANIFEST.in), and the lab (hevems_dev/) beside it as
# in the checkout, so that only the package lists keep it out of the wheel; everything else stays behind
SOURCES = ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "LICENSE", "hevems_cli", "pipelines", "conf", "data",
           "hevems_dev", "hydra_plugins")
BUILD_LITTER = shutil.ignore_patterns("__pycache__", "*.pyc", "*.nbi", "*.nbc", "*.egg-info")
SHIPPED_PREFIX = "hevems_cli/_shipped/"


def _run(cmd: list, cwd: Path, env: dict) -> subprocess.CompletedProcess:
    res = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, text=True, capture_output=True, timeout=300)
    assert res.returncode == 0, f"{cmd} failed ({res.returncode}):\n{res.stdout[-2000:]}\n{res.stderr[-2000:]}"
    return res


def _clean_env(**extra: str) -> dict:
    """The environment of a user's shell: no PYTHONPATH (it would put this checkout first),
    no tracking URI (the store must default to the working directory)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "MLFLOW_TRACKING_URI")}
    return {**env, "HEV_NO_PROGRESS": "1", **extra}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    # a copy, so that the build's own build/ folder starts empty and never lands in the checkout
    src = tmp_path_factory.mktemp("src")
    for name in SOURCES:
        from_, to = ROOT / name, src / name
        if from_.is_dir():
            shutil.copytree(from_, to, ignore=BUILD_LITTER)
        else:
            shutil.copy2(from_, to)
    dist = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "-q",
          "-w", dist, src], src, _clean_env())
    (whl,) = dist.glob("hevems-*.whl")
    return whl


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh environment with the wheel installed; returns its bin/ folder."""
    root = tmp_path_factory.mktemp("venv")
    deps = tmp_path_factory.mktemp("deps")
    for sp in site.getsitepackages():
        for entry in Path(sp).iterdir():
            if entry.name.startswith(("hevems", "__editable__")) or (deps / entry.name).exists():
                continue
            (deps / entry.name).symlink_to(entry)
    _run([sys._base_executable, "-m", "venv", "--without-pip", root], root, _clean_env())
    (fresh_site,) = root.glob("lib/python*/site-packages")
    (fresh_site / "_hevems_test_deps.pth").write_text(f"{deps}\n")
    _run([root / "bin" / "python", "-m", "pip", "install", "--no-deps", "--no-index", "-q", wheel], root,
         _clean_env())
    _seed_numba_cache(fresh_site)
    return root / "bin"


def _seed_numba_cache(site_dir: Path) -> None:
    """The checkout's compiled kernels, beside the installed sources. numba keys an index by the
    sha256 of its source file and an entry by the kernel's bytecode and signature, never by the
    path (numba 0.59+), so the installed copy loads them as it would its own and `hev dp` below
    does not compile every kernel again (30 CPU-s; the warm-up and every DP test compile the
    same sources). An index whose source differs from the wheel's is ignored by numba."""
    for index in (ROOT / "hevems_cli").rglob("__pycache__/*.nb[ic]"):
        to = site_dir / index.relative_to(ROOT)
        to.parent.mkdir(exist_ok=True)
        shutil.copyfile(index, to)


def _checkout_files(folder: Path) -> dict[str, str]:
    return {p.relative_to(folder.parent).as_posix(): sha256_file(p) for p in folder.rglob("*")
            if p.is_file() and "__pycache__" not in p.parts}


def test_wheel_carries_conf_and_data(wheel):
    zf = zipfile.ZipFile(wheel)
    names = set(zf.namelist())
    shipped = {n[len(SHIPPED_PREFIX):]: hashlib.sha256(zf.read(n)).hexdigest()
               for n in names if n.startswith(SHIPPED_PREFIX)}
    assert shipped == _checkout_files(CONF_DIR) | _checkout_files(DATA_DIR)
    assert "hevems_cli/cli.py" in names and "hevems_pipelines/demo.py" in names
    # the stage layer under the project's own name: a top-level `pipelines` would clash with PyPI's
    tops = {n.split("/")[0] for n in names if "/" in n and ".dist-info/" not in n}
    assert tops == {"hevems_cli", "hevems_pipelines", "hydra_plugins"}, tops
    # hydra_plugins is the namespace every Hydra plugin shares: ours adds one subpackage (the
    # sweeper of `hydra/sweeper=optuna`) and no hydra_plugins/__init__.py, which would hide the others
    plugins = {n.split("/")[1] for n in names if n.startswith("hydra_plugins/")}
    assert plugins == {"hev_optuna_sweeper"} and "hydra_plugins/__init__.py" not in names, plugins


def test_wheel_carries_every_module_of_the_product(wheel):
    """Every source file of the package and the stage layer, so that the installed copy runs what the
    checkout runs (the kernels' compile included: `_seed_numba_cache` leaves it to the checkout)."""
    names = set(zipfile.ZipFile(wheel).namelist())
    sources = {p.relative_to(ROOT).as_posix() for p in (ROOT / "hevems_cli").rglob("*.py")}
    stages = {f"hevems_pipelines/{p.name}" for p in (ROOT / "pipelines").glob("*.py")}
    assert sources and stages and not (sources | stages) - names, sorted((sources | stages) - names)


def test_wheel_holds_the_product_not_the_lab(wheel):
    """docs/ARCHITECTURE.md, "Product and lab": the stages and the user benchmarks ship; the docs
    generator, the probes and the sample generators (hevems_dev/, beside it in the build tree) do not."""
    names = set(zipfile.ZipFile(wheel).namelist())
    assert (ROOT / "hevems_dev" / "docs" / "driver.py").is_file()  # the lab exists, and was in the build tree
    assert not [n for n in names if n.startswith("hevems_dev/") or "docsgen" in n or "/probes/" in n]
    assert {"hevems_cli/bench/harness.py", "hevems_cli/bench/ingest.py", "hevems_cli/ingest/synthetic.py"} <= names


def test_wheel_metadata(wheel):
    meta = zipfile.ZipFile(wheel).read(f"hevems-{__version__}.dist-info/METADATA").decode()
    assert "License-Expression: Apache-2.0" in meta
    assert "License-File: LICENSE" in meta
    licence = zipfile.ZipFile(wheel).read(f"hevems-{__version__}.dist-info/licenses/LICENSE").decode()
    assert licence == (ROOT / "LICENSE").read_text() and "Apache License" in licence
    assert "Requires-Python: >=3.11" in meta
    for extra in ("dev", "cluster", "peers"):
        assert f"Provides-Extra: {extra}" in meta
    assert 'stable-baselines3>=2.3; extra == "peers"' in meta


def _shipped_snapshot(bin_dir: Path) -> dict[str, tuple[int, int]]:
    (shipped,) = bin_dir.parent.glob(f"lib/python*/site-packages/{SHIPPED_PREFIX}")
    return {p.relative_to(shipped).as_posix(): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in shipped.rglob("*") if p.is_file()}


def test_installed_hev_works_from_an_empty_folder(venv, tmp_path):
    hev, env = venv / "hev", _clean_env()
    before = _shipped_snapshot(venv)
    work = tmp_path / "empty"
    work.mkdir()

    assert _run([hev, "--version"], work, env).stdout.split()[-1] == __version__
    assert _run([hev, "demo", "--help"], work, env).stdout.startswith("usage: hev demo")

    listed = {ln.split()[0] for ln in _run([hev, "cycles"], work, env).stdout.splitlines()[1:]}
    standard = {p.stem for p in (DATA_DIR / "cycles" / "standard").glob("*.csv")}
    assert listed == standard | {row["name"] for row in list_trips(DATA_DIR / "catalog")}

    _check_simulate_on_shipped_cycle(hev, work, env)
    _check_dp_on_shipped_trip(hev, work, env)
    _check_ingest_reproduces_shipped_catalog(hev, work, env)

    assert (work / "mlflow.db").is_file() and (work / ".hev_cache" / "dp").is_dir()
    assert _shipped_snapshot(venv) == before, "a stage wrote into the installed package"


def _summary(work: Path, stage: str) -> dict:
    (path,) = (work / "outputs" / stage).glob("*/summary.json")
    return json.loads(path.read_text())


def _check_simulate_on_shipped_cycle(hev: Path, work: Path, env: dict) -> None:
    _run([hev, "simulate", "cycle=udds"], work, env)
    got, udds = _summary(work, "simulate"), Cycle.standard("udds")
    assert got["steps"] == len(udds.speed_mps) - 1
    assert got["distance_km"] == pytest.approx(udds.distance_km, rel=1e-9)
    assert got["fuel_g"] > 0 and got["trace_misses"] == 0


def _check_dp_on_shipped_trip(hev: Path, work: Path, env: dict) -> None:
    # cycle1 is a trip of the shipped catalog: the working directory has none yet
    _run([hev, "dp", "cycle=cycle1"], work, env)
    got = _summary(work, "dp")
    trip_id = named_trips()["cycle1"]["trip_id"]
    (trip,) = [row for row in list_trips(DATA_DIR / "catalog") if row["name"] == trip_id]
    assert got["cycle"] == "cycle1"
    assert got["distance_km"] == pytest.approx(trip["distance_km"], abs=1e-3)
    assert got["infeasible_steps"] == 0


def _check_ingest_reproduces_shipped_catalog(hev: Path, work: Path, env: dict) -> None:
    # the shipped synthetic 10 Hz logs, read from the installed package, into ./data/catalog
    _run([hev, "ingest", "source=can10hz"], work, env)
    written = sorted((work / "data" / "catalog" / "trips").glob("*.parquet"))
    shipped = sorted((DATA_DIR / "catalog" / "trips").glob("can10hz_*.parquet"))
    assert [p.name for p in written] == [p.name for p in shipped] and written
    for w, s in zip(written, shipped, strict=True):
        pd.testing.assert_frame_equal(pd.read_parquet(w), pd.read_parquet(s))
    manifest = json.loads((work / "data" / "catalog" / "manifest.json").read_text())
    assert all(key.startswith("data/raw/can10hz_sample/") for key in manifest)
