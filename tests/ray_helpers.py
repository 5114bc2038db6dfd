"""What the Ray tests share (tests/integration/test_ray_sweep_signals.py: a local Ray the launcher
starts; tests/integration/test_ray_cluster.py: a cluster of `ray start` nodes): the skip where Ray
is not installed, the processes of a Ray read from `ps`, and the runs that are training."""

from __future__ import annotations

import importlib.util
import subprocess

import pytest

needs_ray = pytest.mark.skipif(
    importlib.util.find_spec("ray") is None or importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None,
    reason="ray / hydra-ray-launcher not installed (the `cluster` extra: pip install -e '.[cluster]')")


def ray_processes(root: int) -> dict[int, str]:
    """pid -> name of the processes below `root` (a sweep's local Ray: gcs_server, raylet, workers;
    a `ray start --block` node: the same), read from `ps` (not the launcher's own /proc walk,
    which the tests check)."""
    rows = subprocess.run(["ps", "-e", "-o", "pid=,ppid=,comm="], capture_output=True, text=True, check=True).stdout
    procs = [(int(pid), int(ppid), name) for pid, ppid, name in (r.split(None, 2) for r in rows.splitlines() if r.strip())]
    found: dict[int, str] = {}
    todo = [root]
    while todo:
        parent = todo.pop()
        for pid, ppid, name in procs:
            if ppid == parent and pid not in found:
                found[pid] = name
                todo.append(pid)
    return found


def training_runs(mc, exp_name: str) -> list:
    """The runs of `exp_name` that have logged a metric (their training loop is past its first round)."""
    exp = mc.get_experiment_by_name(exp_name)
    if exp is None:
        return []
    return [r for r in mc.search_runs([exp.experiment_id]) if r.data.metrics]
