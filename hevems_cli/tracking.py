"""MLflow tracking, one helper for every stage.

- Store: `$MLFLOW_TRACKING_URI`, else a SQLite file `mlflow.db` in the working directory
  (MLflow 3 refuses the old ./mlruns file store); artifacts under `./mlartifacts/<experiment>`.
- One experiment per stage (`hev-<stage>`), one run per stage job, the resolved config flattened
  to dotted params, `.hydra/` and `summary.json` as artifacts, tags for upstream runs and input
  content hashes.
- A multirun: `MultirunParentCallback` creates the store, the experiment and one parent run before
  any job starts (parallel jobs on SQLite must not race to create them); each job is a child.
  A job that raises is marked FAILED and the sweep goes on; one interrupted by SIGTERM/SIGINT
  (`StageInterrupted`) is marked KILLED.
- Every run is tagged with the host and pid of its process (`hev.host`, `hev.pid`,
  `hev.pid_start`), so that `orphaned_runs` can find runs left RUNNING by a process that died.
- `check_store` probes the store before a run starts: an unreachable server or an unusable SQLite
  file fails in seconds, in one line, instead of MLflow's minutes of retries and a traceback.
"""

from __future__ import annotations

import logging
import math
import os
import socket
import sqlite3
import time
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import urlparse

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from hevems_cli.errors import HevError, StageInterrupted

log = logging.getLogger(__name__)
PARENT_FILE = ".mlflow_parent_run"
PROBE_TIMEOUT_S = 3.0
# MLflow's own defaults retry a dead HTTP server for minutes; a stage should fail soon instead
HTTP_ENV_DEFAULTS = {"MLFLOW_HTTP_REQUEST_MAX_RETRIES": "2", "MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR": "1",
                     "MLFLOW_HTTP_REQUEST_TIMEOUT": "20"}
WHAT_TO_DO = "fix MLFLOW_TRACKING_URI (or tracking.uri), or set tracking.enabled=false"


def tracking_uri(explicit: str | None = None) -> str:
    if explicit:
        return explicit
    env = os.environ.get("MLFLOW_TRACKING_URI")
    if env:
        return env
    return f"sqlite:///{Path.cwd() / 'mlflow.db'}"


def client(uri: str | None = None):
    """The one place an MLflow client is made (on `uri`, else the default store)."""
    # mlflow is slow to import (1.3 s measured with `python -X importtime`); only stages that
    # track pay for it
    from mlflow.tracking import MlflowClient

    # "Creating initial MLflow database tables..." on every fresh store: noise on a stage's stderr
    logging.getLogger("mlflow.store.db.utils").setLevel(logging.WARNING)
    # against a server MLflow prints "View run ... at: URL" on stdout at every run's end; a stage's
    # stdout is its own ("hev STAGE: wrote ...")
    os.environ.setdefault("MLFLOW_SUPPRESS_PRINTING_URL_TO_STDOUT", "true")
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


def check_store(uri: str | None = None) -> None:
    """Fail fast, in one line, when the store cannot take a run: an HTTP server that does not
    answer, a SQLite file that is corrupt, locked or read-only, a folder we cannot write in."""
    store = tracking_uri(uri)
    scheme = urlparse(store).scheme
    if scheme in ("http", "https"):
        for key, value in HTTP_ENV_DEFAULTS.items():
            os.environ.setdefault(key, value)
        _probe_http(store)
    elif scheme == "sqlite":
        _probe_sqlite(store)


def _probe_http(store: str) -> None:
    url = urlparse(store)
    port = url.port or (443 if url.scheme == "https" else 80)
    try:
        socket.create_connection((url.hostname, port), timeout=PROBE_TIMEOUT_S).close()
    except OSError as exc:
        raise HevError(f"tracking server {store} is unreachable ({exc.strerror or exc}); {WHAT_TO_DO}") from exc


def _sqlite_path(store: str) -> Path | None:
    """The file of a `sqlite:///PATH` URI (None for an in-memory database)."""
    path = store[len("sqlite:///"):] if store.startswith("sqlite:///") else ""
    return Path(path) if path and path != ":memory:" else None


def _probe_sqlite(store: str) -> None:
    path = _sqlite_path(store)
    if path is None:
        return
    if not path.exists():
        folder = path.parent
        if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
            raise HevError(f"tracking store {store}: cannot create the database in {folder}; {WHAT_TO_DO}")
        return
    if not os.access(path, os.R_OK | os.W_OK):
        raise HevError(f"tracking store {store}: the database file is not writable; {WHAT_TO_DO}")
    try:
        con = sqlite3.connect(path, timeout=PROBE_TIMEOUT_S)
        try:
            con.execute("PRAGMA schema_version").fetchone()
            con.execute("BEGIN IMMEDIATE")  # needs the write lock: fails on a locked or read-only file
            con.rollback()
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise HevError(f"tracking store {store}: {exc}; {WHAT_TO_DO}") from exc


def _store_error(store: str, exc: BaseException, doing: str) -> HevError:
    first = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:300]
    return HevError(f"tracking store {store}: {doing} failed ({type(exc).__name__}: {first}); {WHAT_TO_DO}")


def _proc_start_ticks(pid: int) -> str | None:
    """Start time of process `pid` in clock ticks since boot (Linux /proc), to tell a reused pid."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]


def process_tags() -> dict[str, str]:
    """Who runs this: what `orphaned_runs` checks later."""
    pid = os.getpid()
    return {"hev.host": socket.gethostname(), "hev.pid": str(pid), "hev.pid_start": _proc_start_ticks(pid) or ""}


def process_state(tags: dict) -> str:
    """'alive', 'gone' (the process that opened the run is dead: the run is orphaned) or
    'unknown' (another host, or a run without process tags)."""
    pid, host = tags.get("hev.pid"), tags.get("hev.host")
    if not pid or host != socket.gethostname():
        return "unknown"
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return "gone"
    except PermissionError:  # alive, but another user's
        return "alive"
    started = tags.get("hev.pid_start")
    if started and _proc_start_ticks(int(pid)) not in (None, started):
        return "gone"  # the pid now belongs to another process
    return "alive"


def running_runs(mc) -> list:
    """Every run in the store whose status is RUNNING, newest first."""
    ids = [e.experiment_id for e in mc.search_experiments()]
    if not ids:
        return []
    return list(mc.search_runs(ids, filter_string="attributes.status = 'RUNNING'",
                               order_by=["attributes.start_time DESC"], max_results=5000))


def finish_parent(sweep_dir: Path, status: str, uri: str | None = None) -> None:
    """Close the parent run of the sweep in `sweep_dir` (if tracked) with `status`."""
    parent = _read_parent(Path(sweep_dir))
    if parent:
        client(uri).set_terminated(parent, status)


def experiment_id(client, name: str, store: str | None = None) -> str:
    """The id of experiment `name`, created if missing. On a database store its artifacts go to
    ./mlartifacts/<name>; on a tracking server the server decides (it proxies them), so that a
    job on another machine uploads through HTTP instead of writing to a path of its own."""
    exp = client.get_experiment_by_name(name)
    if exp is not None:
        return exp.experiment_id
    remote = urlparse(tracking_uri(store)).scheme in ("http", "https")
    artifacts = None if remote else (Path.cwd() / "mlartifacts" / name).resolve().as_uri()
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
    """An open MLflow run; every method is a no-op when tracking is disabled (run_id None).

    A store that stops answering mid-run is a one-line `HevError` saying where the local outputs
    are (they are kept), not an MLflow traceback."""

    def __init__(self, client=None, run_id: str | None = None, experiment: str | None = None,
                 store: str | None = None, out_dir: Path | None = None):
        self.client = client
        self.run_id = run_id
        self.experiment = experiment
        self.store = store
        self.out_dir = out_dir

    @property
    def active(self) -> bool:
        return self.run_id is not None

    def _call(self, method: str, *args, **kwargs):
        try:
            return getattr(self.client, method)(*args, **kwargs)
        except Exception as exc:  # MLflow / SQLAlchemy / HTTP errors have no common base class
            kept = f"; local outputs are kept in {self.out_dir}" if self.out_dir is not None else ""
            err = _store_error(self.store or "?", exc, method)
            raise HevError(f"{err}{kept}") from exc

    # mlflow.entities imports lazily like client() does: mlflow costs ~1.3 s to import (measured),
    # which a stage with tracking.enabled=false must not pay
    def log_params(self, params: dict) -> None:
        if not self.active:
            return
        from mlflow.entities import Param

        items = [Param(k, str(v)) for k, v in params.items()]
        for i in range(0, len(items), 100):
            self._call("log_batch", self.run_id, params=items[i:i + 100])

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
            self._call("log_batch", self.run_id, metrics=items[i:i + 500])

    def log_metric_series(self, key: str, values, start_step: int = 0) -> None:
        """A whole curve (e.g. reward per episode) in a few batched calls."""
        if not self.active:
            return
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [Metric(key, float(v), now, start_step + i) for i, v in enumerate(values) if math.isfinite(float(v))]
        for i in range(0, len(items), 500):
            self._call("log_batch", self.run_id, metrics=items[i:i + 500])

    def set_tags(self, tags: dict) -> None:
        if not self.active:
            return
        from mlflow.entities import RunTag

        self._call("log_batch", self.run_id, tags=[RunTag(k, str(v)) for k, v in tags.items()])

    def link_upstream(self, role: str, run_id: str | None) -> None:
        """Tag `upstream.<role>` with the run id this run consumed (DP run, train run ...)."""
        if run_id:
            self.set_tags({f"upstream.{role}": run_id})

    def input_hash(self, name: str, digest: str) -> None:
        self.set_tags({f"input_sha256.{name}": digest})

    def log_artifact(self, path: Path, artifact_path: str | None = None) -> None:
        if self.active and Path(path).exists():
            self._call("log_artifact", self.run_id, str(path), artifact_path)

    def log_artifacts(self, path: Path, artifact_path: str | None = None) -> None:
        if self.active and Path(path).is_dir():
            self._call("log_artifacts", self.run_id, str(path), artifact_path)

    def artifact_uri(self) -> str | None:
        if not self.active:
            return None
        return self._call("get_run", self.run_id).info.artifact_uri


def _read_parent(sweep_dir: Path) -> str | None:
    f = sweep_dir / PARENT_FILE
    return f.read_text().strip() if f.exists() else None


@contextmanager
def stage_run(stage: str, cfg, out_dir: Path, sweep_dir: Path | None = None, tags: dict | None = None):
    """Open a run for one stage job; KILLED on `StageInterrupted`, FAILED on another exception,
    FINISHED otherwise. A store that cannot take the run is a one-line `HevError`."""
    tcfg = cfg.tracking
    if not tcfg.enabled:
        yield StageRun()
        return
    sr = _open_run(stage, cfg, out_dir, sweep_dir, tags)
    try:
        yield sr
    except StageInterrupted:
        _finish(sr, out_dir, "KILLED")
        raise
    except BaseException:
        _finish(sr, out_dir, "FAILED")
        raise
    _finish(sr, out_dir, "FINISHED")


def _open_run(stage: str, cfg, out_dir: Path, sweep_dir: Path | None, tags: dict | None) -> StageRun:
    tcfg = cfg.tracking
    store = tracking_uri(tcfg.uri)
    check_store(store)
    run_tags = {"hev.stage": stage, "hev.output_dir": str(Path(out_dir).resolve()), **process_tags()}
    parent = _read_parent(sweep_dir) if sweep_dir is not None else None
    if parent:
        run_tags["mlflow.parentRunId"] = parent
    run_tags.update(dict(tcfg.tags or {}))
    run_tags.update(tags or {})
    exp_name = f"{tcfg.experiment_prefix}-{stage}"
    try:
        mc = client(store)
        exp_id = experiment_id(mc, exp_name, store)
        run = mc.create_run(exp_id, tags=run_tags, run_name=tcfg.run_name or f"{stage}-{Path(out_dir).name}")
        sr = StageRun(mc, run.info.run_id, exp_name, store, Path(out_dir))
    except Exception as exc:  # MLflow / SQLAlchemy / HTTP errors have no common base class
        raise _store_error(store, exc, "opening the run") from exc
    sr.log_params(flatten(cfg))
    return sr


def _finish(sr: StageRun, out_dir: Path, status: str) -> None:
    try:
        sr.log_artifacts(Path(out_dir) / ".hydra", ".hydra")
        sr.log_artifact(Path(out_dir) / "summary.json")
    finally:
        sr._call("set_terminated", sr.run_id, status)


def close_abandoned_sweep(status: str) -> str | None:
    """A sweep whose launcher never reached `on_multirun_end` (a job process killed under a
    process launcher, the launcher interrupted): its children left RUNNING by a dead process are
    marked KILLED and the parent run `status`, so nothing stays RUNNING. Returns the parent id."""
    sweep = MultirunParentCallback.open_sweep
    MultirunParentCallback.open_sweep = None
    if sweep is None:
        return None
    sweep_dir, uri = sweep
    parent = _read_parent(sweep_dir)
    if not parent:
        return None
    mc = client(uri)
    children = mc.search_runs([mc.get_run(parent).info.experiment_id],
                              filter_string=f"tags.mlflow.parentRunId = '{parent}' and attributes.status = 'RUNNING'")
    for run in children:
        if process_state(run.data.tags) != "alive":
            mc.set_terminated(run.info.run_id, "KILLED")
    mc.set_terminated(parent, status)
    return parent


class MultirunParentCallback(Callback):
    """Creates store, experiment and the sweep's parent run once, before any job starts."""

    # (sweep dir, store) of the sweep this process launched, until its end was seen
    open_sweep: tuple[Path, str | None] | None = None

    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        stage = config.hydra.job.name
        tcfg = config.get("tracking")
        if tcfg is None or not tcfg.enabled:
            return
        sweep_dir = Path(config.hydra.sweep.dir)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        check_store(tcfg.uri)
        mc = client(tcfg.uri)
        exp_id = experiment_id(mc, f"{tcfg.experiment_prefix}-{stage}", tcfg.uri)
        overrides = " ".join(config.hydra.overrides.task)
        run = mc.create_run(
            exp_id,
            tags={"hev.stage": stage, "hev.sweep_dir": str(sweep_dir.resolve()), "hev.sweep": overrides,
                  **process_tags()},
            run_name=f"{stage}-sweep-{sweep_dir.name}",
        )
        (sweep_dir / PARENT_FILE).write_text(run.info.run_id)
        MultirunParentCallback.open_sweep = (sweep_dir, tcfg.uri)
        log.info("MLflow parent run %s for the sweep", run.info.run_id)

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        tcfg = config.get("tracking")
        if tcfg is None or not tcfg.enabled:
            return
        parent = _read_parent(Path(config.hydra.sweep.dir))
        MultirunParentCallback.open_sweep = None
        if not parent:
            return
        mc = client(tcfg.uri)
        children = mc.search_runs(
            [mc.get_run(parent).info.experiment_id],
            filter_string=f"tags.mlflow.parentRunId = '{parent}'",
        )
        failed = [r for r in children if r.info.status != "FINISHED"]
        mc.set_terminated(parent, "FAILED" if failed else "FINISHED")
        print(f"hev sweep: parent run {parent} {'FAILED' if failed else 'FINISHED'}")
