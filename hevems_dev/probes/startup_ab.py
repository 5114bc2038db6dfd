"""Whole-process wall and CPU seconds of `hev dp cycle=udds` (or of another command,
`--command="train experiment=smoke cycle=nycc"`) for several source trees, taking turns
(BENCHMARKS.md, "Start-up": the per-change table and the parent-against-branch figures).

    python -m hevems_dev.probes.startup_ab REPEATS [--command="STAGE ARGS"] LABEL=TREE [LABEL=TREE ...] [-- extra overrides]

TREE is a source tree put first on PYTHONPATH, its `pipelines/` as `hevems_pipelines`
(`_turns.tree_pythonpath`; e.g. `git archive COMMIT | tar -x -C DIR`, its numba cache warmed by one
run first: the first run of a fresh tree compiles the kernels). Each run
is in a new empty folder (its own ./mlflow.db and DP cache); after a background-tracked run this
waits, uncounted, until the recorder has logged it, so that it does not load the next run. CPU is
the child's user + sys (`os.wait4`), which the machine's load inflates less than the wall.
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hevems_dev.probes._turns import take_turns, tree_pythonpath, turns_and_trees

HEV = str(Path(sys.executable).with_name("hev"))


def _recorded(folder: str, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    for journal in glob.glob(f"{folder}/outputs/dp/*/tracking_journal.json"):
        while time.monotonic() < deadline:
            try:
                if json.loads(Path(journal).read_text()).get("recorded"):
                    break
            except ValueError:  # being rewritten
                pass
            time.sleep(0.05)


DEFAULT_COMMAND = ["dp", "cycle=udds"]


def _run(tree: str, extra: list[str], command: list[str] = DEFAULT_COMMAND) -> tuple[float, float]:
    folder = tempfile.mkdtemp(prefix="hev-startup-")
    env = dict(os.environ, PYTHONPATH=tree_pythonpath(tree), HEV_NO_PROGRESS="1")
    env.pop("MLFLOW_TRACKING_URI", None)
    t0 = time.perf_counter()
    proc = subprocess.Popen([HEV, *command, *extra], cwd=folder, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)  # reaped here: tell Popen, which would wait again
    wall = time.perf_counter() - t0
    err = proc.stderr.read().decode()[-500:]
    proc.stderr.close()
    if status:
        raise SystemExit(f"{tree}: hev {command[0]} failed: {err}")
    _recorded(folder)
    shutil.rmtree(folder, ignore_errors=True)
    return wall, usage.ru_utime + usage.ru_stime


def main(argv: list[str]) -> None:
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    given = [a.split("=", 1)[1].split() for a in argv if a.startswith("--command=")]
    command = given[-1] if given else DEFAULT_COMMAND
    argv = [a for a in argv if not a.startswith("--command=")]
    repeats, trees = turns_and_trees(argv)
    runs, load = take_turns(trees, repeats, lambda tree: _run(tree, extra, command))
    print(f"hev {' '.join(command)} {' '.join(extra)}: {repeats} repeats taking turns, {load}")
    print(f"  {'tree':<30} {'wall s median [min, max]':>26} {'CPU s median [min]':>20}")
    for label, rs in runs.items():
        w, c = [r[0] for r in rs], [r[1] for r in rs]
        print(f"  {label:<30} {statistics.median(w):>10.2f} [{min(w):.2f}, {max(w):.2f}] "
              f"{statistics.median(c):>12.2f} [{min(c):.2f}]")


if __name__ == "__main__":
    main(sys.argv[1:])
