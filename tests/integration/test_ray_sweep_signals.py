"""SIGTERM / SIGINT to a Ray sweep of `hev train -m hydra/launcher=ray_cluster` with a local Ray
(issue 29, item 3): the sweep exits within seconds in one line, each job checkpoints at the signal,
every run ends KILLED, no process of the local Ray is left, and training resumes from each job's
checkpoint. Before: the launcher aborted (exit 134, a C stack dump from Ray's failure handler)
after Ray's own SIGTERM handler had torn the raylet down under the jobs, which left their runs
RUNNING without a checkpoint.

Skipped where Ray or hydra-ray-launcher is not installed (the `cluster` extra; CI has neither)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hevems_cli import tracking
from hevems_cli.agents.safe_load import load_torch
from hevems_cli.bench import short_cycle_csv
from hevems_cli.tracking import liveness
from tests.ray_helpers import needs_ray, ray_processes, training_runs

pytestmark = needs_ray
EXIT_WITHIN_S = 10.0  # the target, fixed before the run
# a local Ray of 2 CPUs, no dashboard, a small object store (the jobs pass only their configs)
LOCAL_RAY = ["hydra/launcher=ray_cluster", "hydra.launcher.ray.init.address=null", "+hydra.launcher.ray.init.num_cpus=2",
             "+hydra.launcher.ray.init.include_dashboard=false",
             "+hydra.launcher.ray.init.object_store_memory=78643200"]


def _interrupt_mid_run(workdir: Path, common: list[str], sig: int):
    """Start the 2-job sweep, wait until both jobs train, send `sig`; (proc, stderr, seconds to exit,
    time of the signal, the Ray processes seen just before it)."""
    proc = subprocess.Popen([sys.executable, "-m", "hevems_cli.cli", "train", "-m", *LOCAL_RAY, *common,
                             "train.episodes=100000", "seed=0,1", f"hydra.sweep.dir={workdir}/sweep"], cwd=workdir,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    mc = tracking.client()
    try:
        deadline = time.monotonic() + 600  # a loaded machine: Ray itself took minutes to start
        while len(training_runs(mc, "hev-train")) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(1.0)
        assert not list((workdir / "sweep").glob("*/checkpoints/last.pt"))
        ray_pids = ray_processes(proc.pid)
        t_signal = time.time()
        os.killpg(proc.pid, sig) if sig == signal.SIGINT else proc.send_signal(sig)  # Ctrl-C: the whole group
        _out, err = proc.communicate(timeout=120)
        wall_s = time.time() - t_signal
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc, err, wall_s, t_signal, ray_pids


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_a_ray_sweep_checkpoints_every_job_and_leaves_no_ray_process(workdir, sig):
    common = ["experiment=smoke", "cycle=file", f"cycle.path={short_cycle_csv(workdir)}", "train.plots=false",
              "train.checkpoint_every=100000", "train.log_every=1"]  # no checkpoint but the one at the signal
    proc, err, wall_s, t_signal, ray_pids = _interrupt_mid_run(workdir, common, sig)
    assert {"raylet", "gcs_server"} <= set(ray_pids.values()), ray_pids  # the right processes are watched
    print(f"{signal.Signals(sig).name}: exit {proc.returncode} {wall_s:.1f} s after the signal")  # the figure in the docs
    assert proc.returncode == 128 + sig, err[-3000:]
    assert wall_s < EXIT_WITHIN_S, (wall_s, err[-3000:])
    assert "Traceback" not in err and "*** SIGTERM received" not in err, err[-3000:]
    assert f"hev train: sweep interrupted by {signal.Signals(sig).name}" in err
    assert not {p: n for p, n in ray_pids.items() if liveness.running(p)}, ray_pids
    mc = tracking.client()
    runs = mc.search_runs([tracking.experiment_id(mc, "hev-train")])
    assert sorted(r.info.status for r in runs) == ["KILLED"] * 3, err[-3000:]
    for job, seed in (("0", 0), ("1", 1)):  # each job wrote a checkpoint at the signal, and it resumes
        ckpt_path = workdir / "sweep" / job / "checkpoints" / "last.pt"
        assert ckpt_path.stat().st_mtime >= t_signal - 1
        episodes = load_torch(ckpt_path, "checkpoint")["loop"]["episode"]
        res = subprocess.run([sys.executable, "-m", "hevems_cli.cli", "train", *common, f"seed={seed}",
                              f"train.episodes={episodes + 1}", f"resume={workdir / 'sweep' / job}",
                              f"hydra.run.dir={workdir}/resumed{job}"], cwd=workdir, capture_output=True, text=True,
                             timeout=600)
        assert res.returncode == 0, res.stderr[-2000:]
    resumed = [r for r in mc.search_runs([tracking.experiment_id(mc, "hev-train")])
               if r.data.tags.get("upstream.resumed_from")]
    assert len(resumed) == 2 and all(r.info.status == "FINISHED" for r in resumed)
