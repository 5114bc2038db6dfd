"""Hydra's process launchers (submitit_local here; SLURM and Ray share the code path): the parent /
child run scheme, failed-job counting and SIGTERM handling across processes.

Skipped cleanly when hydra-submitit-launcher (the `dev` and `cluster` extras) is not installed."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hevems_cli.bench import short_cycle_csv
from hevems_cli.tracking import client

pytestmark = pytest.mark.skipif(importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is None,
                                reason="hydra-submitit-launcher not installed (pip install -e '.[dev]')")
REPO = Path(__file__).resolve().parents[2]


def _env(workdir: Path) -> dict:
    path = os.pathsep.join(p for p in (str(REPO), os.environ.get("PYTHONPATH", "")) if p)
    return dict(os.environ, PYTHONPATH=path, HEV_NO_PROGRESS="1",
                MLFLOW_TRACKING_URI=f"sqlite:///{workdir / 'mlflow.db'}")


def _hev(args: list[str], workdir: Path, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hevems_cli.cli", *args], cwd=workdir, env=_env(workdir),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def _runs(workdir: Path, stage: str):
    mc = client(f"sqlite:///{workdir / 'mlflow.db'}")
    runs = mc.search_runs([mc.get_experiment_by_name(f"hev-{stage}").experiment_id])
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    children = [r for r in runs if "mlflow.parentRunId" in r.data.tags]
    return parents, children


@pytest.mark.slow
def test_submitit_local_sweep_parent_children_and_a_failed_job(workdir):
    """Two good jobs and one bad one (a cycle file that does not exist): exit 1, the bad job named,
    parent FAILED, the good children FINISHED with their own params."""
    a = short_cycle_csv(workdir)
    b = a.with_name("copy.csv")
    b.write_text(a.read_text())
    proc = _hev(["simulate", "-m", "hydra/launcher=submitit_local", "cycle=file",
                 f"cycle.path={a},{b},missing.csv", f"hydra.sweep.dir={workdir}/sweep"], workdir)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err
    assert "hev sweep: 1 of 3 jobs failed" in err and "Traceback" not in err
    (parent,), children = _runs(workdir, "simulate")
    assert parent.info.status == "FAILED" and len(children) == 3
    by_path = {r.data.params["cycle.path"]: r for r in children}
    assert by_path["missing.csv"].info.status == "FAILED"
    for name in (str(a), str(b)):
        run = by_path[name]
        assert run.info.status == "FINISHED" and run.data.tags["mlflow.parentRunId"] == parent.info.run_id
        # each job ran in a process of its own, not the launcher's
        assert run.data.tags["hev.pid"] != str(proc.pid)
    summaries = [json.loads(p.read_text()) for p in (workdir / "sweep").glob("*/summary.json")]
    assert {s["mlflow_run_id"] for s in summaries} == {by_path[n].info.run_id for n in (str(a), str(b))}


@pytest.mark.slow
def test_sigterm_to_the_launcher_reaches_the_jobs_which_checkpoint_and_end_killed(workdir):
    cyc = short_cycle_csv(workdir)
    proc = _hev(["train", "-m", "hydra/launcher=submitit_local", "experiment=smoke", "cycle=file",
                 f"cycle.path={cyc}", "train.plots=false", "train.episodes=100000", "train.checkpoint_every=1", "seed=0,1",
                 f"hydra.sweep.dir={workdir}/sweep"], workdir)
    try:
        deadline = time.monotonic() + 240
        # both jobs are training once each has saved its first checkpoint
        while time.monotonic() < deadline and len(list((workdir / "sweep").glob("*/checkpoints/last.pt"))) < 2:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=180)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err
    (parent,), children = _runs(workdir, "train")
    assert parent.info.status == "KILLED"
    assert sorted(r.info.status for r in children) == ["KILLED", "KILLED"]
    for job in ("0", "1"):  # each job saved a checkpoint on its way out
        assert (workdir / "sweep" / job / "checkpoints" / "last.pt").stat().st_size > 0
