"""`hydra/launcher=ray_cluster` (and the plugin's `ray`): hydra-ray-launcher's launch, with hev's
stop on SIGTERM/SIGINT (`RayStop` puts it in place of the plugin's own).

The plugin's own launch waits in `ray.get` under the handlers that `ray.init` installs in the
launcher's process: Ray's Python one (`sys.exit`, then the teardown of the local node) and its C
failure handler (a stack dump). A SIGTERM killed the raylet under the running jobs, no job
checkpointed, their runs stayed RUNNING and the process aborted (exit 134). This `launch` submits the
same jobs with the same config node (`hydra.launcher.ray.init` / `.remote`), and:

- starts Ray with SIGINT ignored, which the processes of a local Ray inherit (gcs_server and the
  raylet are in the terminal's process group, which a Ctrl-C reaches: the jobs would lose their
  raylet), then puts back handlers of its own that only note the signal (`_StopRequest`). The
  price: a Ctrl-C while Ray starts is lost; a SIGTERM then (Ray's `sys.exit`) is the sweep's
  stop before any job ran;
- waits for the jobs in short `ray.wait` rounds; on a signal it cancels every job
  (`ray.cancel(force=False)`: Ray calls the SIGINT handler of a running job, the stage runner's
  `interruptible()`, so the job finishes its round, checkpoints and ends its run KILLED, as on
  a signal of its own, on whatever node it runs; a job not started yet never starts), waits at most
  `runner.CHILD_GRACE_S` for them to end, shuts Ray down (a local Ray: every process of it, the
  workers included, is gone before the launcher exits) and raises `StageInterrupted`, which the
  runner turns into the sweep's KILLED parent run and exit 128 + signal.

A job's stage ends an interrupt with `sys.exit`; in a Ray worker that is a return (`_ExitReturns`),
so the worker neither dies with a traceback nor starts a further job of the sweep (the runner's
`_stopping_job_process`).

On a cluster of `ray start` nodes a job runs in the launcher's working directory with its
`MLFLOW_*`/`HEV_*` variables and tags its run with its Ray node (`ray_jobs.as_launcher`); a job
whose worker dies (Ray does not re-run it: `max_retries: 0` in conf/hydra/launcher/ray_cluster.yaml)
is FAILED, its run FAILED, and the other jobs go on (`ray_jobs.record_lost_job`): the sweep exits 1.
"""

from __future__ import annotations

import logging
import os
import signal
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from hydra.core.hydra_config import HydraConfig
from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, JobStatus, configure_log, filter_overrides, run_job, setup_globals
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf, open_dict

from hevems_cli.errors import StageInterrupted
from hevems_cli.tracking import liveness
from hevems_cli.tracking.sweep import JOB_STATUS
from hevems_pipelines import ray_jobs
from hevems_pipelines.runner import CHILD_GRACE_S

log = logging.getLogger(__name__)
WAIT_ROUND_S = 0.2  # how often the launcher looks for a noted signal while the jobs run
PLUGIN_TARGET = "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher"
LEFTOVER_WAIT_S = 3.0  # after ray.shutdown: how long a local Ray's processes get to exit before SIGKILL


class _StopRequest:
    """The first SIGTERM/SIGINT the launcher's process gets while the jobs run (None: none yet)."""

    def __init__(self):
        self.signum: int | None = None

    def note(self, signum: int, _frame) -> None:
        if self.signum is None:
            self.signum = signum


class _ExitReturns:
    """The stage task of a Ray job: its `sys.exit` (an interrupted stage, after it wrote its
    status and closed its run) returns instead of ending the worker."""

    def __init__(self, task_function):
        self.task_function = task_function

    def __call__(self, cfg):
        try:
            return self.task_function(cfg)
        except SystemExit:
            return None


def _run_job(hydra_context, sweep_config, task_function, singleton_state, launcher_side) -> JobReturn:
    """One job in a Ray worker (the plugin's `_run_job`), with Python's Ctrl-C handler back: the
    worker inherited SIGINT ignored (`_ray_session`), and `ray.cancel` calls the SIGINT handler;
    in the launcher's working directory and environment, its run tagged with its node (`ray_jobs`)."""
    signal.signal(signal.SIGINT, signal.default_int_handler)
    setup_globals()
    Singleton.set_state(singleton_state)
    ray_jobs.tag_node(sweep_config)
    HydraConfig.instance().set_config(sweep_config)
    with ray_jobs.as_launcher(launcher_side):
        return run_job(hydra_context=hydra_context, task_function=task_function, config=sweep_config,
                       job_dir_key="hydra.sweep.dir", job_subdir_key="hydra.sweep.subdir")


@contextmanager
def _ray_session(init: dict[str, Any]):
    """`ray.init(**init)` with SIGINT ignored while Ray starts its processes, then the handlers of
    a `_StopRequest` (yielded) until the end; then Ray shut down and, when this process started a
    local Ray, none of its processes left running."""
    import ray

    stop = _StopRequest()
    before = set(liveness.descendant_pids())  # not Ray's: never killed here
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    signal.signal(signal.SIGTERM, stop.note)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        if not ray.is_initialized():
            log.info("Initializing ray with config: %s", init)
            try:
                ray.init(**init)
            except SystemExit:  # Ray's own SIGTERM handlers, set while it starts: no job runs yet
                raise StageInterrupted(signal.SIGTERM) from None
        for sig in previous:  # over Ray's own (Python and C) handlers
            signal.signal(sig, stop.note)
        yield stop
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        _shutdown(ray, before)
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _shutdown(ray, before: set[int]) -> None:
    """`ray.shutdown()` and, for a local Ray started here (this process's descendants but those
    of `before`: gcs_server, raylet, workers; a cluster's processes are none), whatever of it
    outlives `ray.shutdown` by `LEFTOVER_WAIT_S` killed."""
    ours = [pid for pid in liveness.descendant_pids() if pid not in before]
    ray.shutdown()
    _kill(liveness.wait_exited(ours, LEFTOVER_WAIT_S, poll_s=0.05))


def _kill(pids: list[int]) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _wait_or_stop(ray, refs: list, stop: _StopRequest, sweep_dir: Path) -> None:
    """Wait for every job; on a noted signal, cancel them all (each running job checkpoints and
    closes its run KILLED), give them `CHILD_GRACE_S` to end, and raise `StageInterrupted`."""
    pending = list(refs)
    while pending and stop.signum is None:
        _, pending = ray.wait(pending, num_returns=len(pending), timeout=WAIT_ROUND_S)
    if stop.signum is None:
        return
    for ref in refs:
        ray.cancel(ref, force=False)
    deadline = time.monotonic() + CHILD_GRACE_S
    while time.monotonic() < deadline:
        ready, _ = ray.wait(refs, num_returns=len(refs), timeout=WAIT_ROUND_S)
        if len(ready) == len(refs) or not _unclosed_jobs(sweep_dir):
            break
    raise StageInterrupted(stop.signum)


def _unclosed_jobs(sweep_dir: Path) -> list[Path]:
    """The started jobs (a `.hydra` folder) that have not written their `job_status.json` yet."""
    return [p.parent for p in sweep_dir.rglob(".hydra") if p.is_dir() and not (p.parent / JOB_STATUS).exists()]


def launch(launcher, job_overrides, initial_job_idx: int) -> list[JobReturn]:
    """`RayLauncher.launch` of hydra-ray-launcher (`launcher` is its instance, set up by Hydra):
    the plugin's submission, with the stop above."""
    import ray

    setup_globals()
    configure_log(launcher.config.hydra.hydra_logging, launcher.config.hydra.verbose)
    sweep_dir = Path(str(launcher.config.hydra.sweep.dir))
    sweep_dir.mkdir(parents=True, exist_ok=True)
    log.info("Ray Launcher is launching %d jobs, sweep output dir: %s", len(job_overrides), sweep_dir)
    init = OmegaConf.to_container(launcher.ray_cfg.init, resolve=True)
    remote = OmegaConf.to_container(launcher.ray_cfg.remote, resolve=True)
    with _ray_session(init) as stop:
        job = ray.remote(**remote)(_run_job) if remote else ray.remote(_run_job)
        side = ray_jobs.launcher_side()
        jobs = [_submit(launcher, job, overrides, initial_job_idx + i, side) for i, overrides in enumerate(job_overrides)]
        refs = [ref for ref, _cfg in jobs]
        _wait_or_stop(ray, refs, stop, sweep_dir)
        return [_result(ray, launcher, ref, cfg, sweep_dir) for ref, cfg in jobs]


def _submit(launcher, job, overrides, idx: int, side: dict):
    log.info("\t#%d : %s", idx, " ".join(filter_overrides(overrides)))
    sweep_config = launcher.hydra_context.config_loader.load_sweep_config(launcher.config, list(overrides))
    with open_dict(sweep_config):
        sweep_config.hydra.job.id = f"job_id_for_{idx}"
        sweep_config.hydra.job.num = idx
    ref = job.remote(hydra_context=launcher.hydra_context, sweep_config=sweep_config,
                     task_function=_ExitReturns(launcher.task_function), singleton_state=Singleton.get_state(),
                     launcher_side=side)
    return ref, sweep_config


def _result(ray, launcher, ref, sweep_config, sweep_dir: Path) -> JobReturn:
    """The job's return; for a job Ray lost (its worker or node died: `ray.get` raises), its
    status and run FAILED and a return of a job that failed, as `StageTask` gives (the sweep
    goes on, and `SweepOutcome` counts it)."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayError as exc:
        out_dir = ray_jobs.job_dir(sweep_config)
        ray_jobs.record_lost_job(str(launcher.config.hydra.job.name), launcher.config.get("tracking"),
                                 int(sweep_config.hydra.job.num), sweep_dir.resolve(), out_dir, exc)
        return JobReturn(overrides=list(sweep_config.hydra.overrides.task), cfg=sweep_config, working_dir=str(out_dir),
                         task_name=str(launcher.config.hydra.job.name), status=JobStatus.COMPLETED,
                         _return_value=None)


class RayStop(Callback):
    """The multirun callback (conf/hydra/default.yaml) that gives hydra-ray-launcher's
    `RayLauncher` the `launch` above, before the sweep starts; other launchers are left alone.
    Hydra instantiates a launcher only from the `hydra_plugins` namespace, so hev replaces the
    plugin's method rather than configure a launcher class of its own."""

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        if config.hydra.launcher.get("_target_") == PLUGIN_TARGET:
            from hydra_plugins.hydra_ray_launcher.ray_launcher import RayLauncher

            RayLauncher.launch = launch
