"""SIGTERM / SIGINT to the default joblib sweep of `hev train -m` (issue 29, item 2): the sweep
exits within seconds, each job checkpoints at the signal, every run ends KILLED, and training
resumes from each job's checkpoint. Before: the launcher waited 60 s on every child, the
resource trackers included, while joblib killed the workers without a checkpoint."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hevems_cli import tracking
from hevems_cli.agents.safe_load import load_torch
from hevems_cli.bench import short_cycle_csv
from tests.inprocess import run_hev

EXIT_WITHIN_S = 10.0  # the target, fixed before the run


def _training_runs(db: Path) -> int:
    """Runs that have logged a metric (their training loop is past its first round)."""
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.5)
        try:
            return con.execute("SELECT count(DISTINCT run_uuid) FROM metrics").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_a_joblib_sweep_checkpoints_every_job_and_exits_in_seconds(workdir, sig):
    common = ["experiment=smoke", "cycle=file", f"cycle.path={short_cycle_csv(workdir)}", "train.plots=false",
              "train.checkpoint_every=100000", "train.log_every=1"]  # no checkpoint but the one at the signal
    proc = subprocess.Popen([sys.executable, "-m", "hevems_cli.cli", "train", "-m", *common, "train.episodes=100000",
                             "seed=0,1", f"hydra.sweep.dir={workdir}/sweep"], cwd=workdir, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 400
        while _training_runs(workdir / "mlflow.db") < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.5)
        assert not list((workdir / "sweep").glob("*/checkpoints/last.pt"))
        t_signal = time.time()
        os.killpg(proc.pid, sig) if sig == signal.SIGINT else proc.send_signal(sig)  # Ctrl-C: the whole group
        _out, err = proc.communicate(timeout=120)
        wall_s = time.time() - t_signal
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err
    assert wall_s < EXIT_WITHIN_S, (wall_s, err[-2000:])
    mc = tracking.client()
    runs = mc.search_runs([tracking.experiment_id(mc, "hev-train")])
    assert sorted(r.info.status for r in runs) == ["KILLED"] * 3, err[-2000:]
    for job, seed in (("0", 0), ("1", 1)):  # each job wrote a checkpoint at the signal, and it resumes
        ckpt_path = workdir / "sweep" / job / "checkpoints" / "last.pt"
        assert ckpt_path.stat().st_mtime >= t_signal - 1
        episodes = load_torch(ckpt_path, "checkpoint")["loop"]["episode"]
        # the resume in this process (tests/inprocess.py): what it reads is the checkpoint, not a process
        res = run_hev("train", *common, f"seed={seed}", f"train.episodes={episodes + 1}",
                      f"resume={workdir / 'sweep' / job}", f"hydra.run.dir={workdir}/resumed{job}", cwd=workdir)
        assert res.returncode == 0, res.stderr[-2000:]
    resumed = [r for r in mc.search_runs([tracking.experiment_id(mc, "hev-train")])
               if r.data.tags.get("upstream.resumed_from")]
    assert len(resumed) == 2 and all(r.info.status == "FINISHED" for r in resumed)
