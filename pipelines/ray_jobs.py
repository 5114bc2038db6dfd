"""A Ray job away from its launcher (`hydra/launcher=ray_cluster`, pipelines/ray_launcher.py): what
the job takes from the launcher's process, and what the launcher records for a job Ray lost.

A job of a process launcher (joblib, submitit_local) is a child of the launcher's process: it has
its working directory and its environment. A Ray worker has neither: it is a child of the raylet
of its node, started by `ray start` in another folder (another machine) with another environment.
Without `as_launcher`, a job of `hev train -m hydra/launcher=ray_cluster` on a `ray start` cluster
wrote its job folder under the raylet's folder (the launcher counted no job: `hydra.sweep.dir` is
relative by default), tracked into the raylet's folder's `mlflow.db` (no MLFLOW_TRACKING_URI) as
a run without a parent, and read a `data/` there before the shipped one (`paths.resolve_input`).
So each job runs, for its duration, in the launcher's working directory (where the node has that
folder: one shared file system, as on SLURM) with the launcher's `MLFLOW_*` and `HEV_*` variables,
and tags its run with the Ray node it ran on (`hev.ray_node`).

A job whose worker died under it (SIGKILL, the out-of-memory killer, its node lost) never closes
its run nor writes its `job_status.json`; Ray reports it to the launcher (`ray.get` raises a
`RayError`). conf/hydra/launcher/ray_cluster.yaml sets `max_retries: 0`, so that is the job's end:
`record_lost_job` writes its status FAILED (what `SweepOutcome` counts: the sweep exits 1) and
marks its MLflow run FAILED. The run is found by its output folder (`hev.output_dir`) among the
RUNNING children of the sweep's parent, not by the pid of the process that opened it: that process
was on whatever node Ray chose, where `liveness.process_state` cannot look.
"""

from __future__ import annotations

import copy
import logging
import os
import sys
from contextlib import contextmanager
from pathlib import Path

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, open_dict

from hevems_cli.io import write_json_atomic
from hevems_cli.tracking.store import client, tracking_uri
from hevems_cli.tracking.sweep import JOB_STATUS, read_parent

log = logging.getLogger(__name__)
FORWARDED_ENV = ("MLFLOW_", "HEV_")  # prefixes of the launcher's variables each job gets
NODE_TAG = "hev.ray_node"  # the MLflow tag of the Ray node id a job ran on


def launcher_side() -> dict:
    """What a job takes from the launcher's process: its working directory and its hev/MLflow variables."""
    return {"cwd": os.getcwd(), "env": {k: v for k, v in os.environ.items() if k.startswith(FORWARDED_ENV)}}


@contextmanager
def as_launcher(side: dict):
    """In a Ray worker, for one job: the launcher's working directory (when this node has it) and
    variables (`launcher_side`); the worker's own back afterwards (a worker runs several jobs)."""
    cwd, saved = os.getcwd(), {k: os.environ.get(k) for k in side["env"]}
    os.environ.update(side["env"])
    if os.path.isdir(side["cwd"]):
        os.chdir(side["cwd"])
    else:
        log.warning("the launcher's working directory %s is not on this node: the job runs in %s", side["cwd"], cwd)
    try:
        yield
    finally:
        os.chdir(cwd)
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def tag_node(sweep_config: DictConfig) -> None:
    """Add the Ray node this job runs on to the tags of its run (`tracking.tags`)."""
    import ray

    if sweep_config.get("tracking") is not None:
        with open_dict(sweep_config):
            sweep_config.tracking.tags[NODE_TAG] = ray.get_runtime_context().get_node_id()


def job_dir(sweep_config: DictConfig) -> Path:
    """The job's output folder, `hydra.sweep.dir/hydra.sweep.subdir`, as the job resolves it (its
    `${hydra:job.num}` read from a HydraConfig of the job's own config), absolute."""
    hc = HydraConfig.instance()
    before, job_cfg = hc.cfg, copy.deepcopy(sweep_config)
    hc.set_config(job_cfg)
    try:
        return (Path(str(job_cfg.hydra.sweep.dir)) / str(job_cfg.hydra.sweep.subdir)).resolve()
    finally:
        hc.cfg = before


def record_lost_job(stage: str, tcfg, num: int, sweep_dir: Path, out_dir: Path, exc: BaseException) -> None:
    """A job whose Ray worker died: one line on stderr, its status FAILED (an empty `.hydra` marks
    the folder a job's, for a job that died before Hydra made it) and its RUNNING run FAILED."""
    msg = f"its Ray worker died ({type(exc).__name__}: {str(exc).strip().splitlines()[0][:200]})"
    print(f"hev {stage}: job {num} failed: {msg}", file=sys.stderr)
    try:
        (out_dir / ".hydra").mkdir(parents=True, exist_ok=True)
        write_json_atomic(out_dir / JOB_STATUS, {"status": "FAILED", "error": msg})
    except OSError as err:
        log.warning("could not write the status of job %d in %s: %s", num, out_dir, err)
    if tcfg is not None and tcfg.enabled:
        try:
            _fail_run(tcfg, sweep_dir, out_dir)
        except Exception as err:  # the store went away too: `hev runs --repair` fixes it later
            log.warning("could not mark the run of job %d FAILED: %s", num, err)


def _fail_run(tcfg, sweep_dir: Path, out_dir: Path) -> None:
    parent = read_parent(sweep_dir)
    if not parent:
        return
    mc = client(tracking_uri(tcfg.uri))
    children = mc.search_runs([mc.get_run(parent).info.experiment_id],
                              filter_string=f"tags.mlflow.parentRunId = '{parent}' and attributes.status = 'RUNNING'")
    for run in children:
        if run.data.tags.get("hev.output_dir") == str(out_dir):
            mc.set_terminated(run.info.run_id, "FAILED")
