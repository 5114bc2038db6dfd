"""The one harness every `hev bench NAME` shares (hevems_cli/bench/harness.py): hand-made figures."""

import math
import types

from hevems_cli.bench import harness


def test_machine_line_is_the_cpu_then_the_parts_and_the_load_only_when_asked(monkeypatch):
    monkeypatch.setattr(harness, "cpu_name", lambda: "CPU X, 2 CPUs")
    monkeypatch.setattr(harness, "load_now", lambda: 1.26)
    fake = types.SimpleNamespace(__name__="numpy", __version__="9.9")
    assert harness.machine(harness.version(fake), "torch threads 1") == "CPU X, 2 CPUs, numpy 9.9, torch threads 1"
    assert harness.machine(harness.version(fake, "np"), load=True) == "CPU X, 2 CPUs (load 1.3 at start), np 9.9"
    assert harness.python().startswith("Python 3.")


def test_spread_and_its_text_over_repeats():
    assert harness.spread([3, 1, 2]) == {"median": 2.0, "min": 1.0, "max": 3.0, "n": 3}
    assert harness.spread_text([3, 1, 2], ".1f") == "2.0 [1.0, 3.0]"
    assert harness.spread_text([4.25]) == "4.25"  # one repeat: no range
    assert harness.spread_cell({"median": 5.0, "min": 4.0, "max": 6.0, "n": 2}, ".0f") == "5 [4, 6]"


def test_median_range_skips_missing_values_and_always_shows_the_range():
    assert harness.median_range([1, None, 2.5, math.nan, 3], ".1f") == "2.5 [1.0, 3.0]"
    assert harness.median_range([2], ".0f") == "2 [2, 2]"
    assert harness.median_range([None, math.nan], ".1f") == "-"
    assert harness.median_or_none([None, 1, 3, 2]) == 2
    assert harness.median_or_none([None]) is None


def test_cells_floats_to_decimals_and_missing_to_a_dash():
    assert [harness.cell(x) for x in (None, math.nan, 1.25, 3, "a")] == ["-", "-", "1.2", "3", "a"]
    assert harness.cell(1.234, 2) == "1.23"


def test_short_cycle_is_209_s_from_standstill_to_standstill(tmp_path):
    import pandas as pd

    df = pd.read_csv(harness.short_cycle_csv(tmp_path))
    assert len(df) == 210 and df["time_s"].iloc[-1] - df["time_s"].iloc[0] == 209
    assert df["speed_mps"].iloc[0] == 0 and df["speed_mps"].iloc[-1] == 0


POOL_SCRIPT = """
import multiprocessing as mp, os, sys, time
from concurrent.futures import ProcessPoolExecutor
from hevems_cli.bench.harness import exit_with_parent

def pid_then_sleep(_):
    print(os.getpid(), flush=True)
    time.sleep(120)

if __name__ == "__main__":
    pool = ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"), initializer=exit_with_parent)
    pool.submit(pid_then_sleep, 0)
    time.sleep(120)
"""


def test_a_pool_worker_exits_when_its_bench_is_killed(tmp_path):
    """SIGKILL to the process that made the pool: its worker, mid-task (a 120 s sleep), is gone
    within a few polls instead of finishing the task orphaned."""
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "pool.py"
    script.write_text(POOL_SCRIPT)
    with subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True) as bench:
        worker = int(bench.stdout.readline())
        os.kill(bench.pid, signal.SIGKILL)
        bench.wait()
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and _alive(worker):
        time.sleep(0.2)
    alive = _alive(worker)
    if alive:
        os.kill(worker, signal.SIGKILL)
    assert not alive


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ", 1)[1][0] != "Z"
    except FileNotFoundError:
        return False
