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
- `tracking.mode=background` (a single run): the stage logs into a `JournalRun` (no mlflow import),
  writes `tracking_journal.json` in its folder and a detached recorder (`hevems_cli.recorder`)
  logs it to MLflow after the stage, drawing first the figures the stage deferred to it
  (`JournalRun.defer_figure`); `hev runs --repair` records any journal a dead recorder left
  (docs/ARCHITECTURE.md, "Tracking").
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import math
import os
import socket
import sqlite3
import subprocess
import sys
import time
import uuid
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import urlparse

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from hevems_cli.errors import HevError, StageInterrupted
from hevems_cli.io import write_json_atomic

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
    store = tracking_uri(uri)
    db = _sqlite_path(store) if store.startswith("sqlite:///") else None
    if db is None or not db.parent.is_dir() or _has_tables(db):
        return MlflowClient(tracking_uri=store)
    # two processes opening a new SQLite store both run MLflow's schema migrations and one fails
    # ("table ... already exists"): a background recorder and the next `hev` command do that
    with open(db.parent / f".{db.name}.init-lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        return MlflowClient(tracking_uri=store)


def _has_tables(db: Path) -> bool:
    """A SQLite file whose MLflow schema is complete (its alembic version stamped)."""
    if not db.is_file():
        return False
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=PROBE_TIMEOUT_S)
        try:
            return con.execute("SELECT count(*) FROM alembic_version").fetchone()[0] > 0
        finally:
            con.close()
    except sqlite3.Error:  # no such table yet, or busy: take the lock
        return False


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
    if _zombie(int(pid)):
        return "gone"  # dead, not yet reaped (a detached recorder's parent may never reap it)
    return "alive"


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return False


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

    # a stage draws its figures itself unless its run can leave them to a recorder (JournalRun)
    defers_figures = False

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
    FINISHED otherwise. A store that cannot take the run is a one-line `HevError`.

    `tracking.mode=background` (a single run, not a sweep's job): a `JournalRun` records instead,
    and a detached recorder logs it to MLflow after the stage (no MLflow import in the stage)."""
    tcfg = cfg.tracking
    if not tcfg.enabled:
        yield StageRun()
        return
    background = str(tcfg.get("mode") or "sync") == "background" and sweep_dir is None
    sr = _open_journal(stage, cfg, out_dir, tags) if background else _open_run(stage, cfg, out_dir, sweep_dir, tags)
    try:
        yield sr
    except StageInterrupted:
        _close(sr, out_dir, "KILLED")
        raise
    except BaseException:
        _close(sr, out_dir, "FAILED")
        raise
    _close(sr, out_dir, "FINISHED")


def _close(sr: StageRun, out_dir: Path, status: str) -> None:
    if isinstance(sr, JournalRun):
        sr.finish(status)
    else:
        _finish(sr, out_dir, status)


def _run_tags(stage: str, tcfg, out_dir: Path, extra: dict | None) -> dict[str, str]:
    tags = {"hev.stage": stage, "hev.output_dir": str(Path(out_dir).resolve()), **process_tags()}
    tags.update(dict(tcfg.tags or {}))
    tags.update(extra or {})
    return tags


def _open_run(stage: str, cfg, out_dir: Path, sweep_dir: Path | None, tags: dict | None) -> StageRun:
    tcfg = cfg.tracking
    store = tracking_uri(tcfg.uri)
    check_store(store)
    parent = _read_parent(sweep_dir) if sweep_dir is not None else None
    run_tags = _run_tags(stage, tcfg, out_dir, {"mlflow.parentRunId": parent} if parent else None)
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


# --- background mode: a journal in the run folder, logged to MLflow by a detached recorder -------
#
# The stage writes `tracking_journal.json` (everything a StageRun would have logged, the status,
# the store) atomically and a pointer to it in the store's pending folder, then starts
# `python -m hevems_cli.recorder JOURNAL` in its own session, so that it outlives the stage. The
# recorder replays the journal, fills `mlflow_run_id` into summary.json, marks the journal recorded
# and removes the pointer; then it records any other pending journal whose recorder died.
# `hev runs` lists pending journals, `hev runs --repair` records them: a killed recorder loses nothing.

JOURNAL = "tracking_journal.json"
JOURNAL_LOCK = ".tracking_journal.lock"
RECORDER_LOG = "tracking_recorder.log"
JOURNAL_FORMAT = 1


def _now_ms() -> int:
    return int(time.time() * 1000)


def pending_dir(store: str) -> Path:
    """Where the pointers to the unrecorded journals of `store` live: beside a SQLite file, else
    under $HEV_PENDING_DIR (default ~/.cache/hevems/pending), one folder per store URI."""
    db = _sqlite_path(store) if urlparse(store).scheme == "sqlite" else None
    if db is not None:
        return db.parent / f"{db.name}.hev-pending"
    root = Path(os.environ.get("HEV_PENDING_DIR") or "~/.cache/hevems/pending").expanduser()
    return root / hashlib.sha256(store.encode()).hexdigest()[:16]


class JournalRun(StageRun):
    """What a StageRun would log, kept for the recorder (`run_id` stays None in the stage)."""

    def __init__(self, header: dict, out_dir: Path):
        super().__init__(None, None, header["experiment"], header["store"], Path(out_dir))
        self.journal = {**header, "params": {}, "metrics": [], "tags": {}, "artifacts": [], "figures": []}

    defers_figures = True

    def defer_figure(self, plot: str, data: Path, path: Path, title: str, label: str,
                     artifact_path: str | None = None) -> None:
        """`plots.FIGURES[plot]` of the trajectory parquet `data`, drawn to `path` by the recorder
        before it logs the artifacts (so the stage never imports matplotlib)."""
        png = str(Path(path).resolve())
        self.journal["figures"].append({"plot": plot, "data": str(Path(data).resolve()), "label": label,
                                        "path": png, "title": title})
        self.journal["artifacts"].append(["file", png, artifact_path])

    @property
    def active(self) -> bool:
        return True

    def log_params(self, params: dict) -> None:
        self.journal["params"].update({k: str(v) for k, v in params.items()})

    def log_metrics(self, metrics: dict, step: int | None = None) -> None:
        now = _now_ms()
        self.journal["metrics"] += [
            [k, float(v), now, step or 0] for k, v in metrics.items()
            if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(float(v))]

    def log_metric_series(self, key: str, values, start_step: int = 0) -> None:
        now = _now_ms()
        self.journal["metrics"] += [[key, float(v), now, start_step + i] for i, v in enumerate(values)
                                    if math.isfinite(float(v))]

    def set_tags(self, tags: dict) -> None:
        self.journal["tags"].update({k: str(v) for k, v in tags.items()})

    def log_artifact(self, path: Path, artifact_path: str | None = None) -> None:
        if Path(path).exists():
            self.journal["artifacts"].append(["file", str(Path(path).resolve()), artifact_path])

    def log_artifacts(self, path: Path, artifact_path: str | None = None) -> None:
        if Path(path).is_dir():
            self.journal["artifacts"].append(["dir", str(Path(path).resolve()), artifact_path])

    def artifact_uri(self) -> str | None:
        return None  # not known before the recorder has run

    def finish(self, status: str) -> Path:
        """Write the journal and its pointer, start the recorder; returns the journal's path."""
        self.log_artifacts(self.out_dir / ".hydra", ".hydra")
        self.log_artifact(self.out_dir / "summary.json")
        self.journal.update(status=status, end_ms=_now_ms())
        path = write_json_atomic(self.out_dir / JOURNAL, self.journal)
        pointer = pending_dir(self.journal["store"]) / f"{self.journal['id']}.json"
        pointer.parent.mkdir(parents=True, exist_ok=True)
        stage = self.journal["run_tags"].get("hev.stage")
        write_json_atomic(pointer, {"journal": str(path.resolve()), "stage": stage})
        try:
            pid = spawn_recorder(path)
        except OSError as exc:  # the journal is kept: `hev runs --repair` records it
            log.warning("could not start the tracking recorder (%s); `hev runs --repair` records %s", exc, path)
            return path
        write_json_atomic(pointer, {"journal": str(path.resolve()), "stage": stage, "recorder_pid": pid,
                                    "recorder_pid_start": _proc_start_ticks(pid) or ""})
        return path


def _open_journal(stage: str, cfg, out_dir: Path, tags: dict | None) -> JournalRun:
    tcfg = cfg.tracking
    store = tracking_uri(tcfg.uri)
    check_store(store)
    run_tags = _run_tags(stage, tcfg, out_dir, {"hev.tracking_mode": "background"})
    run_tags.update(tags or {})
    header = {"format": JOURNAL_FORMAT, "id": uuid.uuid4().hex, "store": store, "cwd": str(Path.cwd()),
              "experiment": f"{tcfg.experiment_prefix}-{stage}", "start_ms": _now_ms(),
              "run_name": tcfg.run_name or f"{stage}-{Path(out_dir).name}", "run_tags": run_tags}
    jr = JournalRun(header, out_dir)
    jr.log_params(flatten(cfg))
    return jr


def spawn_recorder(journal: Path) -> int:
    """Start the recorder of `journal` in a session of its own (it survives the stage's exit and
    the stage's Ctrl-C); its output goes to tracking_recorder.log beside the journal."""
    with open(journal.with_name(RECORDER_LOG), "ab") as out:
        proc = subprocess.Popen([sys.executable, "-m", "hevems_cli.recorder", str(journal)],
                                stdin=subprocess.DEVNULL, stdout=out, stderr=out, start_new_session=True,
                                close_fds=True, cwd=str(journal.parent))
    _RECORDERS.append(proc)  # kept so that an in-process caller reaps it (no zombie warning)
    return proc.pid


_RECORDERS: list[subprocess.Popen] = []


@contextmanager
def _journal_lock(journal: Path):
    """Yields True when this process holds the journal (another recorder may be at it: False)."""
    with open(journal.with_name(JOURNAL_LOCK), "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            yield False
            return
        try:
            yield True
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def read_journal(journal: Path) -> dict:
    try:
        return json.loads(Path(journal).read_text())
    except (OSError, ValueError) as exc:
        raise HevError(f"{journal}: not a readable tracking journal ({exc})") from exc


def record_journal(journal: Path) -> str | None:
    """Log a journal to MLflow (once: a recorded journal is skipped, one held by another recorder
    too). A run left behind by a recorder killed halfway is deleted and recorded anew. Returns the
    run id, or None when another recorder holds the journal."""
    journal = Path(journal).resolve()
    with _journal_lock(journal) as mine:
        if not mine:
            return None
        j = read_journal(journal)
        with _working_dir(j["cwd"]):  # a relative store URI, new experiments' ./mlartifacts: the stage's
            if not j.get("recorded"):
                try:
                    j = _replay(journal, j)
                except HevError:
                    raise
                except Exception as exc:  # MLflow / SQLAlchemy / HTTP errors have no common base class
                    raise _store_error(j["store"], exc, f"recording {journal}") from exc
            _drop_pointer(j, journal)
        return j["recorded"]["run_id"]


@contextmanager
def _working_dir(folder: str):
    previous = Path.cwd()
    os.chdir(folder)
    try:
        yield
    finally:
        os.chdir(previous)


def _replay(journal: Path, j: dict) -> dict:
    store = j["store"]
    check_store(store)
    mc = client(store)
    if j.get("partial_run_id"):
        try:
            mc.delete_run(j["partial_run_id"])
        except Exception as exc:  # gone already, or never created
            log.info("partial run %s: %s", j["partial_run_id"], exc)
    exp_id = experiment_id(mc, j["experiment"], store)
    tags = {**j["run_tags"], **process_tags()}  # this process holds the run RUNNING: `hev runs` checks it
    run = mc.create_run(exp_id, start_time=j["start_ms"], tags=tags, run_name=j["run_name"])
    run_id = run.info.run_id
    write_json_atomic(journal, {**j, "partial_run_id": run_id})
    sr = StageRun(mc, run_id, j["experiment"], store, journal.parent)
    sr.log_params(j["params"])
    _log_metric_rows(sr, j["metrics"])
    sr.set_tags(j["tags"])
    _render_figures(j.get("figures") or [])
    _fill_run_id(journal.parent / "summary.json", run_id)
    for kind, path, artifact_path in j["artifacts"]:
        (sr.log_artifacts if kind == "dir" else sr.log_artifact)(Path(path), artifact_path)
    sr._call("set_terminated", run_id, j["status"], j["end_ms"])
    done = {**j, "partial_run_id": None, "recorded": {"run_id": run_id, "at_ms": _now_ms()}}
    write_json_atomic(journal, done)
    return done


def _log_metric_rows(sr: StageRun, rows: list) -> None:
    from mlflow.entities import Metric  # lazy like StageRun's: only the recorder imports mlflow

    items = [Metric(k, v, ts, step) for k, v, ts, step in rows]
    for i in range(0, len(items), 500):
        sr._call("log_batch", sr.run_id, metrics=items[i:i + 500])


def _render_figures(figures: list[dict]) -> None:
    """The figures the stage deferred, drawn before the artifacts are logged; one that cannot be
    drawn is a warning in the recorder's log, not a lost run."""
    if not figures:
        return
    # matplotlib costs 0.45 s to import (python -X importtime): only a recorder with figures pays
    from hevems_cli.plots import render_deferred

    for problem in render_deferred(figures):
        log.warning("%s", problem)


def _fill_run_id(summary: Path, run_id: str) -> None:
    """The stage wrote `mlflow_run_id: null` (and `figures_pending` when it left its figures to
    the recorder); the run exists now, its figures are drawn."""
    if summary.is_file():
        data = json.loads(summary.read_text())
        data["mlflow_run_id"] = run_id
        data.pop("figures_pending", None)
        write_json_atomic(summary, data)


def _drop_pointer(j: dict, journal: Path) -> None:
    pointer = pending_dir(j["store"]) / f"{j['id']}.json"
    pointer.unlink(missing_ok=True)


def pending_journals(store: str) -> list[dict]:
    """The unrecorded journals of `store`: {'pointer', 'journal', 'stage', 'recorder'} with
    recorder 'alive', 'gone' or 'none' (never started), oldest first."""
    folder = pending_dir(store)
    found = []
    for pointer in sorted(folder.glob("*.json"), key=_mtime) if folder.is_dir() else []:
        try:
            info = json.loads(pointer.read_text())
        except (OSError, ValueError):
            continue  # recorded meanwhile (removed), or damaged: the next listing sees it
        pid = info.get("recorder_pid")
        state = "none" if pid is None else process_state({"hev.pid": str(pid), "hev.host": socket.gethostname(),
                                                          "hev.pid_start": info.get("recorder_pid_start")})
        found.append({"pointer": pointer, "journal": Path(info["journal"]), "stage": info.get("stage") or "?",
                      "recorder": state})
    return found


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:  # removed by its recorder meanwhile
        return 0.0


def record_pending(store: str, skip_alive: bool = True) -> list[tuple[Path, str | None]]:
    """Record every pending journal of `store` whose recorder is not running; (journal, run id or
    an error text) for each one tried. A pointer to a journal that no longer exists is dropped."""
    done = []
    for p in pending_journals(store):
        if skip_alive and p["recorder"] == "alive":
            continue
        if not p["journal"].is_file():
            p["pointer"].unlink(missing_ok=True)
            done.append((p["journal"], "journal gone (folder deleted): nothing to record"))
            continue
        try:
            done.append((p["journal"], record_journal(p["journal"])))
        except HevError as exc:
            done.append((p["journal"], f"error: {exc}"))
    return done


def wait_recorded(out_dir: Path, timeout_s: float = 60.0, poll_s: float = 0.1) -> str | None:
    """The MLflow run id of a background-tracked run folder once its recorder has logged it, None
    when there is no journal (tracked in sync mode, or not tracked); `HevError` after `timeout_s`."""
    journal = Path(out_dir) / JOURNAL
    deadline = time.monotonic() + timeout_s
    while journal.is_file():
        recorded = read_journal(journal).get("recorded")
        if recorded:
            return recorded["run_id"]
        if time.monotonic() > deadline:
            raise HevError(f"{journal}: not recorded after {timeout_s:.0f} s (`hev runs` says why)")
        time.sleep(poll_s)
    return None
