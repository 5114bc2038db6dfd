"""`stage_run`: the run one stage job gets, opened before the stage and closed with its outcome.

Tracking off: a `StageRun` that logs nothing. `tracking.mode=sync` (and every job of a sweep): an
MLflow run opened now (`StageRun`), a child of the sweep's parent run under `-m`.
`tracking.mode=background` (a single run): a `JournalRun`, logged by a detached recorder after the
stage (`tracking.journal`). KILLED on `StageInterrupted`, FAILED on another exception, FINISHED
otherwise.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

from hevems_cli import interrupts
from hevems_cli.errors import StageInterrupted
from hevems_cli.tracking.journal import open_journal
from hevems_cli.tracking.run import StageRun, flatten, run_tags
from hevems_cli.tracking.store import check_store, client, experiment_id, store_error, tracking_uri
from hevems_cli.tracking.sweep import read_parent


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
    with interrupts.deferred():  # a signal while the run opens is raised below, where it ends KILLED
        sr = open_journal(stage, cfg, out_dir, tags) if background else _open_run(stage, cfg, out_dir, sweep_dir, tags)
    try:
        interrupts.check()
        yield sr
    except StageInterrupted:
        sr.finish("KILLED")
        raise
    except BaseException:
        sr.finish("FAILED")
        raise
    sr.finish("FINISHED")


def _open_run(stage: str, cfg, out_dir: Path, sweep_dir: Path | None, tags: dict | None) -> StageRun:
    tcfg = cfg.tracking
    store = tracking_uri(tcfg.uri)
    check_store(store)
    parent = read_parent(sweep_dir) if sweep_dir is not None else None
    all_tags = run_tags(stage, tcfg, out_dir, {"mlflow.parentRunId": parent} if parent else None)
    all_tags.update(tags or {})
    exp_name = f"{tcfg.experiment_prefix}-{stage}"
    try:
        mc = client(store)
        exp_id = experiment_id(mc, exp_name, store)
        run = mc.create_run(exp_id, tags=all_tags, run_name=tcfg.run_name or f"{stage}-{Path(out_dir).name}")
        sr = StageRun(mc, run.info.run_id, exp_name, store, Path(out_dir))
    except Exception as exc:  # MLflow / SQLAlchemy / HTTP errors have no common base class
        raise store_error(store, exc, "opening the run") from exc
    sr.log_params(flatten(cfg))
    return sr
