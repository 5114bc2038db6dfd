"""MLflow tracking, one helper for every stage.

- Store: `$MLFLOW_TRACKING_URI`, else a SQLite file `mlflow.db` in the working directory
  (MLflow 3 refuses the old ./mlruns file store); artifacts under `./mlartifacts/<experiment>`.
- One experiment per stage (`hev-<stage>`), one run per stage job, the resolved config flattened
  to dotted params, `.hydra/` and `summary.json` as artifacts, tags for upstream runs and input
  content hashes.
- A multirun: `MultirunParentCallback` creates the store, the experiment and one parent run before
  any job starts (parallel jobs on SQLite must not race to create them); each job is a child.
  A job that raises is marked FAILED and the sweep goes on.
"""

from __future__ import annotations

import logging
import math
import os
import time
from contextlib import contextmanager
from pathlib import Path

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from hevems_cli.errors import HevError

log = logging.getLogger(__name__)
PARENT_FILE = ".mlflow_parent_run"


def tracking_uri(explicit: str | None = None) -> str:
    if explicit:
        return explicit
    env = os.environ.get("MLFLOW_TRACKING_URI")
    if env:
        return env
    return f"sqlite:///{Path.cwd() / 'mlflow.db'}"


def client(uri: str | None = None):
    """The one place an MLflow client is made (on `uri`, else the default store)."""
    # mlflow is slow to import (~2 s); only stages that track pay for it
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=tracking_uri(uri))


def resolve_run(ref: str | Path, artifact_path: str, uri: str | None = None) -> Path:
    """A run's file or folder `artifact_path` as a local path, from a reference that is either
    a local path (the run's output dir, the artifact itself, or a file inside the artifact folder)
    or an MLflow run id.

    For a run id: the run's output dir when it is still on this machine (tag `hev.output_dir`),
    else the artifact downloaded from the store. Raises `HevError` in one line otherwise."""
    p = Path(ref).expanduser()
    if p.exists():
        name = Path(artifact_path).name
        for folder in (p, p.parent) if p.is_file() else (p,):  # a file: the folder it is in
            if (folder / artifact_path).exists():
                return folder / artifact_path
            if folder.name == name:
                return folder
        raise HevError(f"{ref}: no {artifact_path} in that folder")
    store = tracking_uri(uri)
    c = client(store)
    try:
        run = c.get_run(str(ref))
    except Exception as exc:  # mlflow raises its own exception types for unknown ids
        raise HevError(f"{ref}: neither a local folder nor a run id in the tracking store {store}") from exc
    out = run.data.tags.get("hev.output_dir")
    local = Path(out) / artifact_path if out else None
    # an emptied folder left behind is not the artifact: the store still has it
    if local is not None and (local.is_file() or (local.is_dir() and any(local.iterdir()))):
        return local
    import mlflow.artifacts

    try:
        return Path(mlflow.artifacts.download_artifacts(run_id=str(ref), artifact_path=artifact_path,
                                                        tracking_uri=store))
    except Exception as exc:  # missing artifact of a failed or foreign run
        raise HevError(f"run {ref}: has no artifact {artifact_path}") from exc


def experiment_id(client, name: str) -> str:
    exp = client.get_experiment_by_name(name)
    if exp is not None:
        return exp.experiment_id
    artifacts = (Path.cwd() / "mlartifacts" / name).resolve().as_uri()
    try:
        return client.create_experiment(name, artifact_location=artifacts)
    except Exception:  # created meanwhile by a parallel job
        exp = client.get_experiment_by_name(name)
        if exp is None:
            raise
        return exp.experiment_id


def flatten(cfg, prefix: str = "") -> dict[str, str]:
    """A resolved config as dotted keys -> strings (MLflow params)."""
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    out: dict[str, str] = {}
    if isinstance(cfg, dict):
        for k, v in cfg.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif isinstance(cfg, list):
        out[prefix[:-1]] = ",".join(map(str, cfg))[:6000]
    else:
        out[prefix[:-1]] = str(cfg)[:6000]
    return out


class StageRun:
    """An open MLflow run; every method is a no-op when tracking is disabled (run_id None)."""

    def __init__(self, client=None, run_id: str | None = None, experiment: str | None = None):
        self.client = client
        self.run_id = run_id
        self.experiment = experiment

    @property
    def active(self) -> bool:
        return self.run_id is not None

    def log_params(self, params: dict) -> None:
        if not self.active:
            return
        from mlflow.entities import Param

        items = [Param(k, str(v)) for k, v in params.items()]
        for i in range(0, len(items), 100):
            self.client.log_batch(self.run_id, params=items[i:i + 100])

    def log_metrics(self, metrics: dict, step: int | None = None) -> None:
        if not self.active:
            return
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [
            Metric(k, float(v), now, step or 0)
            for k, v in metrics.items()
            if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(float(v))
        ]
        for i in range(0, len(items), 500):
            self.client.log_batch(self.run_id, metrics=items[i:i + 500])

    def log_metric_series(self, key: str, values, start_step: int = 0) -> None:
        """A whole curve (e.g. reward per episode) in a few batched calls."""
        if not self.active:
            return
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [Metric(key, float(v), now, start_step + i) for i, v in enumerate(values) if math.isfinite(float(v))]
        for i in range(0, len(items), 500):
            self.client.log_batch(self.run_id, metrics=items[i:i + 500])

    def set_tags(self, tags: dict) -> None:
        if not self.active:
            return
        from mlflow.entities import RunTag

        self.client.log_batch(self.run_id, tags=[RunTag(k, str(v)) for k, v in tags.items()])

    def link_upstream(self, role: str, run_id: str | None) -> None:
        """Tag `upstream.<role>` with the run id this run consumed (DP run, train run ...)."""
        if run_id:
            self.set_tags({f"upstream.{role}": run_id})

    def input_hash(self, name: str, digest: str) -> None:
        self.set_tags({f"input_sha256.{name}": digest})

    def log_artifact(self, path: Path, artifact_path: str | None = None) -> None:
        if self.active and Path(path).exists():
            self.client.log_artifact(self.run_id, str(path), artifact_path)

    def log_artifacts(self, path: Path, artifact_path: str | None = None) -> None:
        if self.active and Path(path).is_dir():
            self.client.log_artifacts(self.run_id, str(path), artifact_path)

    def artifact_uri(self) -> str | None:
        if not self.active:
            return None
        return self.client.get_run(self.run_id).info.artifact_uri


def _read_parent(sweep_dir: Path) -> str | None:
    f = sweep_dir / PARENT_FILE
    return f.read_text().strip() if f.exists() else None


@contextmanager
def stage_run(stage: str, cfg, out_dir: Path, sweep_dir: Path | None = None, tags: dict | None = None):
    """Open a run for one stage job; FAILED on exception, FINISHED otherwise."""
    tcfg = cfg.tracking
    if not tcfg.enabled:
        yield StageRun()
        return
    mc = client(tcfg.uri)
    exp_name = f"{tcfg.experiment_prefix}-{stage}"
    exp_id = experiment_id(mc, exp_name)
    run_tags = {"hev.stage": stage, "hev.output_dir": str(Path(out_dir).resolve())}
    parent = _read_parent(sweep_dir) if sweep_dir is not None else None
    if parent:
        run_tags["mlflow.parentRunId"] = parent
    run_tags.update(dict(tcfg.tags or {}))
    run_tags.update(tags or {})
    run = mc.create_run(exp_id, tags=run_tags, run_name=tcfg.run_name or f"{stage}-{Path(out_dir).name}")
    sr = StageRun(mc, run.info.run_id, exp_name)
    sr.log_params(flatten(cfg))
    try:
        yield sr
    except BaseException:
        _finish(sr, out_dir, "FAILED")
        raise
    _finish(sr, out_dir, "FINISHED")


def _finish(sr: StageRun, out_dir: Path, status: str) -> None:
    try:
        sr.log_artifacts(Path(out_dir) / ".hydra", ".hydra")
        sr.log_artifact(Path(out_dir) / "summary.json")
    finally:
        sr.client.set_terminated(sr.run_id, status)


class MultirunParentCallback(Callback):
    """Creates store, experiment and the sweep's parent run once, before any job starts."""

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        stage = config.hydra.job.name
        tcfg = config.get("tracking")
        if tcfg is None or not tcfg.enabled:
            return
        sweep_dir = Path(config.hydra.sweep.dir)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        mc = client(tcfg.uri)
        exp_id = experiment_id(mc, f"{tcfg.experiment_prefix}-{stage}")
        overrides = " ".join(config.hydra.overrides.task)
        run = mc.create_run(
            exp_id,
            tags={"hev.stage": stage, "hev.sweep_dir": str(sweep_dir.resolve()), "hev.sweep": overrides},
            run_name=f"{stage}-sweep-{sweep_dir.name}",
        )
        (sweep_dir / PARENT_FILE).write_text(run.info.run_id)
        log.info("MLflow parent run %s for the sweep", run.info.run_id)

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        tcfg = config.get("tracking")
        if tcfg is None or not tcfg.enabled:
            return
        parent = _read_parent(Path(config.hydra.sweep.dir))
        if not parent:
            return
        mc = client(tcfg.uri)
        children = mc.search_runs(
            [mc.get_run(parent).info.experiment_id],
            filter_string=f"tags.mlflow.parentRunId = '{parent}'",
        )
        failed = [r for r in children if r.info.status != "FINISHED"]
        mc.set_terminated(parent, "FAILED" if failed else "FINISHED")
        print(f"hev sweep: {len(children) - len(failed)} of {len(children)} jobs finished; parent run {parent}")
