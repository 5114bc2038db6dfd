"""Fill numba's on-disk cache once, on every core, before the test workers start.

On a fresh clone no kernel is in numba's cache (`__pycache__/*.nbi|*.nbc` beside each source file),
and every process that meets a kernel before some process has written it compiles it again: the
two xdist workers and each `hev` process that a test starts. Measured on the 2-core machine, a cold
`make test` spent about 230 CPU-s more than a warm one (626 s against 486 s of wall), while compiling
everything once costs about 56 CPU-s. So the controller (tests/conftest.py, `pytest_sessionstart`)
runs the parts below, one process each, side by side, and the workers start on a warm cache.

A part is a list of `hev` commands, untracked, on short cycles and coarse grids, run in one process
(tests/inprocess.py): what they compile is what the stages use. Between them the parts reach every
cached kernel of the stages (the model, ECMS, DP, SDP and the RL environment); a kernel only a test
calls, or a signature only a test uses, is compiled where it is met, as before. This only fills a
cache: numba checks each entry against its source file, so a stale entry is compiled again, and a
test gives the same result either way.

`python -m tests.numba_warmup PART` runs one part (0 .. len(PARTS) - 1) in a temporary folder.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
KERNEL_ROOTS = ("hevems_cli",)

_UNTRACKED = ["tracking.enabled=false"]
_COARSE_DP = ["dp.soc_step=0.01", "dp.pe_step_w=2000"]
# an SDP of two trips on a coarse grid (seconds, not the default's minutes of CPU); the lab probe
# tests use it too (tests/integration/lab/test_dev_probes.py)
SDP_COARSE = ("driver.trips=[cmap_4112082_1_20070703T072005,cmap_4112082_1_20070703T134035]", "sdp.soc_step=0.02",
              "sdp.pe_step_w=4000", "sdp.tol_g=2")

# two parts of about the same compile time (each compiles the model's functions, which both need)
PARTS: tuple[tuple[tuple[str, ...], ...], ...] = (
    (("simulate", "cycle=nycc", "plots=false", *_UNTRACKED),
     ("simulate", "cycle=nycc", "controller=ecms", "plots=false", *_UNTRACKED),
     ("train", "experiment=smoke", "cycle=nycc", "agent=ddpg", "train.plots=false", *_UNTRACKED)),
    (("dp", "cycle=nycc", *_COARSE_DP, "dp.plots=false", *_UNTRACKED),
     ("sdp", *SDP_COARSE, "cycle=nycc",
      "sdp.plots=false", *_UNTRACKED),
     # the expert's implied equivalence actions (env/factor_action.py)
     ("train", "experiment=smoke", "cycle=nycc", "agent=ddpg_expert", "train.plots=false", *_COARSE_DP,
      *_UNTRACKED)),
)
# the plain numpy reference of DP, which only tests and benchmarks call
NOT_WARMED = ("hevems_cli/dp/reference.py",)

_CACHED_JIT = re.compile(r"cache\s*=\s*True")


def warmed_sources() -> list[Path]:
    """The source files that declare a cached numba kernel the parts compile."""
    return sorted(p for top in KERNEL_ROOTS for p in (ROOT / top).rglob("*.py")
                  if p.relative_to(ROOT).as_posix() not in NOT_WARMED
                  and _CACHED_JIT.search(p.read_text(encoding="utf-8")))


def cache_is_warm() -> bool:
    """Every kernel source has at least one numba index newer than itself (numba rejects an index
    older than its source). A cheap look at file times, not numba's own check: a signature missing
    from a warm index is compiled where it is met."""
    for src in warmed_sources():
        indexes = list((src.parent / "__pycache__").glob(f"{src.stem}.*.nbi"))
        if not indexes or max(p.stat().st_mtime for p in indexes) < src.stat().st_mtime:
            return False
    return True


def warm_up(log=print) -> None:
    """Run every part in its own process, side by side; a part that fails is reported, not raised
    (the tests then compile what they need, and say what is wrong)."""
    if cache_is_warm():
        return
    start = time.perf_counter()
    env = {**os.environ, "HEV_NO_PROGRESS": "1"}
    procs = [subprocess.Popen([sys.executable, "-m", "tests.numba_warmup", str(i)], cwd=ROOT, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for i in range(len(PARTS))]
    for i, proc in enumerate(procs):
        _, err = proc.communicate()
        if proc.returncode != 0:
            log(f"numba warm-up: part {i} failed ({proc.returncode}): {err.strip().splitlines()[-1:]}")
    log(f"numba warm-up: {len(PARTS)} parts side by side in {time.perf_counter() - start:.0f} s")


def run_part(index: int) -> int:
    from tests.inprocess import run_hev

    with tempfile.TemporaryDirectory(prefix="hev-numba-warmup-") as tmp:
        for i, argv in enumerate(PARTS[index]):
            res = run_hev(*argv, f"hydra.run.dir={Path(tmp) / f'{i}-{argv[0]}'}", cwd=Path(tmp),
                          env={**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{tmp}/mlflow.db"})
            if res.returncode != 0:
                print(f"hev {' '.join(argv)}: exit {res.returncode}\n{res.stderr}", file=sys.stderr)
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(run_part(int(sys.argv[1])))
