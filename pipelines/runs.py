"""`hev runs [--repair]`: MLflow runs left RUNNING, and whether the process that opened them lives;
background-tracked stages whose journal is not in MLflow yet.

A job killed by SIGKILL, the OOM killer or a power cut cannot close its run; its `hev.host` and
`hev.pid` tags (set by `tracking.stage_run`) say which process it was. `--repair` records the
pending journals whose recorder is not running (`tracking.mode=background`), then marks the runs
whose process is gone KILLED; runs of another host (or without the tags) are listed, never touched.
"""

from __future__ import annotations

import sys
import time

from hevems_cli.errors import HevError
from hevems_cli.tracking import (
    check_store,
    client,
    pending_journals,
    process_state,
    record_pending,
    running_runs,
    tracking_uri,
)


def _row(run, state: str) -> str:
    tags = run.data.tags
    started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(run.info.start_time / 1000))
    return (f"{run.info.run_id:<32}  {tags.get('hev.stage', '?'):<8}  {started}  "
            f"{tags.get('hev.host', '?')}:{tags.get('hev.pid', '?'):<8}  {state}")


def _pending(store: str, repair: bool) -> None:
    """The journals not in MLflow yet; with `repair`, record those whose recorder is not running."""
    if repair:
        for journal, result in record_pending(store):
            print(f"recorded {journal}: {result or 'held by another recorder'}")
    pending = pending_journals(store)
    if not pending:
        return
    print(f"{len(pending)} journal(s) not in MLflow yet (tracking.mode=background):")
    for p in pending:
        print(f"  {p['stage']:<8}  recorder {p['recorder']:<5}  {p['journal']}")
    if not repair and any(p["recorder"] != "alive" for p in pending):
        print("`hev runs --repair` records those whose recorder is not running")


def main(repair: bool = False, uri: str | None = None) -> int:
    """Print the pending journals and the RUNNING runs; with `repair`, record the journals and mark
    the orphaned runs KILLED. Exit code 0, or 2 on a store that cannot be read."""
    store = tracking_uri(uri)
    try:
        check_store(store)
        _pending(store, repair)
        mc = client(store)
        found = [(r, process_state(r.data.tags)) for r in running_runs(mc)]
    except HevError as exc:
        print(f"hev runs: error: {exc}", file=sys.stderr)
        return 2
    if not found:
        print(f"no RUNNING runs in {store}")
        return 0
    print(f"{'run_id':<32}  {'stage':<8}  {'started':<19}  host:pid  process")
    for run, state in found:
        print(_row(run, state))
    orphans = [r for r, state in found if state == "gone"]
    if repair:
        for run in orphans:
            mc.set_terminated(run.info.run_id, "KILLED")
        print(f"marked {len(orphans)} orphaned run(s) KILLED")
    elif orphans:
        print(f"{len(orphans)} run(s) whose process is gone: `hev runs --repair` marks them KILLED")
    return 0
