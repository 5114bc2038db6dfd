"""The test zygote (tests/hev_zygote.py): a `hev` forked through `HEV_FAST` answers as a fresh `hev`
process does, on the outputs, the exit status and the signals that the tests using it look at."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.hev_zygote import ENV_VAR, HEV_FAST, HEV_SCRIPT, PYTHON_C_FAST

QUICK = ["tracking.enabled=false", "plots=false"]
# a stage that runs until it is stopped: a training of many episodes on a short standard cycle
LONG = ["train", "experiment=smoke", "cycle=nycc", "train.episodes=100000", "train.plots=false",
        "tracking.enabled=false"]


def _start_long(cmd: list[str], cwd: Path, run_dir: Path, env: dict | None = None, **kw) -> subprocess.Popen:
    """`LONG` into `run_dir`, returned once its job has started (Hydra wrote run_dir/.hydra)."""
    env = dict(os.environ, HEV_NO_PROGRESS="1") if env is None else env
    proc = subprocess.Popen([*cmd, *LONG, f"hydra.run.dir={run_dir}"], cwd=cwd, env=env, **kw)
    deadline = time.monotonic() + 120
    while not (run_dir / ".hydra").is_dir():
        assert proc.poll() is None and time.monotonic() < deadline, "the stage did not start"
        time.sleep(0.05)
    time.sleep(1)
    return proc


def _both(args: list[str], cwd: Path, env: dict | None = None) -> tuple:
    env = dict(os.environ, HEV_NO_PROGRESS="1") if env is None else env
    return tuple(subprocess.run([*cmd, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
                 for cmd in (HEV_FAST, [HEV_SCRIPT]))


def _cmdline(pid: int) -> str:
    return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()


def test_the_zygote_serves_this_worker():
    assert os.environ.get(ENV_VAR) and Path(os.environ[ENV_VAR]).exists()


@pytest.mark.parametrize("args", [["--version"], ["simulate", "cycle=nope"], ["simulate", "vehicle.mass_kg=-1"],
                                  ["simulate", "cycle=nycc", *QUICK, "hydra.run.dir=out"]])
def test_a_forked_hev_prints_and_exits_as_a_fresh_one(args, tmp_path):
    forked, fresh = _both(args, tmp_path)
    assert (forked.returncode, forked.stdout, forked.stderr) == (fresh.returncode, fresh.stdout, fresh.stderr)


@pytest.mark.parametrize("code", ["import sys; print(sys.argv, sys.path[0] == ''); sys.exit(3)",
                                  "raise ValueError('bad')", "import sys; sys.exit('a message')",
                                  "import os, signal; os.kill(os.getpid(), signal.SIGUSR1)"])
def test_python_c_forked_prints_and_exits_as_a_fresh_interpreter(code, tmp_path):
    import sys

    forked, fresh = (subprocess.run([*cmd, code, "x", "y"], cwd=tmp_path, capture_output=True, text=True, timeout=60)
                     for cmd in (PYTHON_C_FAST, [sys.executable, "-c"]))
    assert (forked.returncode, forked.stdout, forked.stderr) == (fresh.returncode, fresh.stdout, fresh.stderr)


def test_a_sigterm_is_passed_on_and_the_exit_status_comes_back(tmp_path):
    codes = []
    for cmd in (HEV_FAST, [HEV_SCRIPT]):
        proc = _start_long(cmd, tmp_path, tmp_path / str(len(codes)), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
        proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=120)
        codes.append((proc.returncode, err.strip().splitlines()[-1:]))
    assert codes[0][0] == codes[1][0] == 128 + signal.SIGTERM, codes
    assert [line.replace("/0", "/X").replace("/1", "/X") for line in codes[0][1]] == \
        [line.replace("/0", "/X").replace("/1", "/X") for line in codes[1][1]]


def test_killing_the_stand_in_ends_the_forked_hev(tmp_path):
    proc = _start_long(HEV_FAST, tmp_path, tmp_path / "run", stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    before = {p.name for p in Path("/proc").iterdir() if p.name.isdigit()}
    forked = [int(p) for p in before if p != str(proc.pid) and _is_forked_dp(int(p), tmp_path)]
    assert len(forked) == 1, forked
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 5
    while Path(f"/proc/{forked[0]}").exists() and time.monotonic() < deadline:
        try:
            if Path(f"/proc/{forked[0]}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                break
        except OSError:
            break
        time.sleep(0.02)
    assert time.monotonic() < deadline, "the forked hev outlived its stand-in"


def _is_forked_dp(pid: int, cwd: Path) -> bool:
    try:
        return os.readlink(f"/proc/{pid}/cwd") == str(cwd) and "hev_zygote.py" in _cmdline(pid)
    except OSError:
        return False


def test_an_environment_it_cannot_serve_gets_the_real_hev(tmp_path):
    env = dict(os.environ, HEV_NO_PROGRESS="1", NUMBA_NUM_THREADS="1")  # numba reads it at import
    proc = _start_long(HEV_FAST, tmp_path, tmp_path / "run", env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
    try:
        assert _cmdline(proc.pid).split()[1:3] == [HEV_SCRIPT, "train"]  # hev_fast became hev: the same pid
    finally:
        proc.kill()
        proc.wait()


LOAD_KERNELS = """
import json
import sys
from numba.core import event
from hevems_cli.dp import kernel as dp_kernel
from tests.inprocess import run_hev
sys.path.insert(0, sys.argv[1])
import hev_zygote

# at least these signatures are in the cache (compiled here if it is cold)
assert run_hev("simulate", "cycle=nycc", "tracking.enabled=false", "plots=false",
               f"hydra.run.dir={sys.argv[2]}", cwd=sys.argv[2]).returncode == 0
compiled = []

class Compiles(event.Listener):
    def on_start(self, e):
        compiled.append(e.data["dispatcher"].py_func.__qualname__)

    def on_end(self, e):
        pass

with event.install_listener("numba:compile", Compiles()):
    loaded = hev_zygote.load_cached_kernels()
print(json.dumps({"loaded": loaded, "compiled": compiled, "parallel": len(dp_kernel.backward_numba.overloads)}))
"""


def test_the_zygote_loads_cached_kernels_compiles_none_and_leaves_the_parallel_ones(tmp_path):
    """What the zygote does before it forks (tests/hev_zygote.py, `load_cached_kernels`), in a
    fresh interpreter: it loads kernels from numba's cache, compiles nothing, and leaves the
    `parallel=True` kernels (DP's backward pass) to the forked process."""
    import sys

    res = subprocess.run([sys.executable, "-c", LOAD_KERNELS, str(Path(__file__).parents[1]), str(tmp_path)],
                         cwd=Path(__file__).parents[2], capture_output=True, text=True, timeout=300,
                         env=dict(os.environ, HEV_NO_PROGRESS="1"))
    assert res.returncode == 0, res.stderr[-2000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    # the simulation's own kernels at least; none compiled; DP's parallel backward pass not loaded
    assert got["loaded"] >= 3 and got["compiled"] == [] and got["parallel"] == 0, got
