"""Background tracking (`tracking.mode=background`, a single run): a journal in the run folder,
logged to MLflow after the stage by a detached recorder.

The stage logs into a `JournalRun` (no mlflow import) and at its end writes `tracking_journal.json`
(everything a StageRun would have logged, the status, the store) atomically, and a pointer to it in
the store's pending folder, then starts `python -m hevems_cli.recorder JOURNAL` in its own
session, so that it outlives the stage. The recorder draws first the figures the stage deferred
to it (`JournalRun.defer_figure`), replays the journal, fills `mlflow_run_id` into summary.json,
marks the journal recorded and removes the pointer; then it records any other pending journal
whose recorder died. `hev runs` lists pending journals, `hev runs --repair` records them: a killed
recorder loses nothing (docs/ARCHITECTURE.md, "Tracking").
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import math
import os
import socket
import subprocess
import sys
import time
import uuid
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import urlparse

from hevems_cli.errors import HevError
from hevems_cli.io import write_json_atomic
from hevems_cli.tracking.liveness import process_state, process_tags, start_ticks
from hevems_cli.tracking.run import StageRun, flatten, run_tags
from hevems_cli.tracking.store import (
    check_store,
    client,
    experiment_id,
    sqlite_path,
    store_error,
    tracking_uri,
)

log = logging.getLogger(__name__)

JOURNAL = "tracking_journal.json"
JOURNAL_LOCK = ".tracking_journal.lock"
RECORDER_LOG = "tracking_recorder.log"
JOURNAL_FORMAT = 1


def _now_ms() -> int:
    return int(time.time() * 1000)


def pending_dir(store: str) -> Path:
    """Where the pointers to the unrecorded journals of `store` live: beside a SQLite file, else
    under $HEV_PENDING_DIR (default ~/.cache/hevems/pending), one folder per store URI."""
    db = sqlite_path(store) if urlparse(store).scheme == "sqlite" else None
    if db is not None:
        return db.parent / f"{db.name}.hev-pending"
    root = Path(os.environ.get("HEV_PENDING_DIR") or "~/.cache/hevems/pending").expanduser()
    return root / hashlib.sha256(store.encode()).hexdigest()[:16]


class JournalRun(StageRun):
    """What a StageRun would log, kept for the recorder (`run_id` stays None in the stage).

    `active` (it records), but `client` is None: the stage never imports mlflow for its own run;
    a stage that reads the store makes a client of its own (`tracking.client(run.store)`)."""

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
                                    "recorder_pid_start": start_ticks(pid) or ""})
        return path


def open_journal(stage: str, cfg, out_dir: Path, tags: dict | None) -> JournalRun:
    tcfg = cfg.tracking
    store = tracking_uri(tcfg.uri)
    check_store(store)
    all_tags = run_tags(stage, tcfg, out_dir, {"hev.tracking_mode": "background"})
    all_tags.update(tags or {})
    header = {"format": JOURNAL_FORMAT, "id": uuid.uuid4().hex, "store": store, "cwd": str(Path.cwd()),
              "experiment": f"{tcfg.experiment_prefix}-{stage}", "start_ms": _now_ms(),
              "run_name": tcfg.run_name or f"{stage}-{Path(out_dir).name}", "run_tags": all_tags}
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
                    raise store_error(j["store"], exc, f"recording {journal}") from exc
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
