"""Whether a process lives, read from Linux /proc: every /proc parse of the project is here.

- A run is tagged with the host and pid of the process that opened it (`process_tags`: `hev.host`,
  `hev.pid`, `hev.pid_start`), so that `hev runs` can tell a run left RUNNING by a dead process
  (`process_state`); the start time in clock ticks tells a reused pid.
- A zombie (dead, not yet reaped: a detached recorder's parent may never reap it) counts as dead.
- The stage runner forwards a signal to its job processes (`child_pids`) and waits for them to
  exit (`wait_exited`); the Ray launcher makes sure no process of the local Ray it started outlives
  it (`descendant_pids`).
"""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path


def _stat_fields(pid: int | str) -> list[str] | None:
    """The fields of /proc/PID/stat after the command name (state, ppid, ...; the name may hold
    spaces and parentheses, hence the split at the last ')'); None when there is no such process."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()


def start_ticks(pid: int) -> str | None:
    """Start time of process `pid` in clock ticks since boot, to tell a reused pid."""
    fields = _stat_fields(pid)
    return None if fields is None else fields[19]


def zombie(pid: int) -> bool:
    fields = _stat_fields(pid)
    return fields is not None and fields[0] == "Z"


def running(pid: int) -> bool:
    """The process exists and is not a zombie."""
    fields = _stat_fields(pid)
    return fields is not None and fields[0] != "Z"


def process_tags() -> dict[str, str]:
    """Who runs this: what `process_state` checks later."""
    pid = os.getpid()
    return {"hev.host": socket.gethostname(), "hev.pid": str(pid), "hev.pid_start": start_ticks(pid) or ""}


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
    if started and start_ticks(int(pid)) not in (None, started):
        return "gone"  # the pid now belongs to another process
    if zombie(int(pid)):
        return "gone"  # dead, not yet reaped (a detached recorder's parent may never reap it)
    return "alive"


def _children_by_parent() -> dict[int, list[int]]:
    """ppid -> the pids of its children, for every process now in /proc."""
    tree: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = _stat_fields(stat.parent.name)
            if fields is not None:
                tree.setdefault(int(fields[1]), []).append(int(stat.parent.name))
        except (ValueError, IndexError):
            continue
    return tree


def child_pids() -> list[int]:
    """The direct children of this process (a process launcher's job processes)."""
    return _children_by_parent().get(os.getpid(), [])


def descendant_pids(root: int | None = None) -> list[int]:
    """Every process below `root` (default: this one), children before grandchildren: a local Ray's
    gcs_server and raylet, and the raylet's workers."""
    tree, found = _children_by_parent(), []
    todo = [os.getpid() if root is None else root]
    while todo:
        kids = tree.get(todo.pop(0), [])
        found += kids
        todo += kids
    return found


def job_pids() -> list[int]:
    """The direct children that run jobs: `child_pids` without the resource trackers of
    multiprocessing and loky (they ignore SIGTERM/SIGINT and outlive the jobs by design)."""
    found = []
    for pid in child_pids():
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
        except OSError:
            continue
        if b"resource_tracker" not in cmd:
            found.append(pid)
    return found


def wait_exited(pids: list[int], timeout_s: float, poll_s: float = 0.2) -> list[int]:
    """Wait until every process of `pids` has exited (or is a zombie), at most `timeout_s`;
    returns those still running."""
    deadline = time.monotonic() + timeout_s
    while pids and time.monotonic() < deadline:
        pids = [p for p in pids if running(p)]
        time.sleep(poll_s)
    return pids
