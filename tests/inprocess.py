"""`hev ARGS` run inside the test process, for tests where the process is not the thing under test.

A fresh `hev` process spends 5-10 s of CPU importing MLflow (its SQLAlchemy store alone ~6 s),
Hydra, pandas and numba before it does anything; the pytest worker has imported them once. The
command goes through Typer's command tree (typer's CliRunner) to `run_hydra`, as `hev STAGE` does
(tests/integration/test_startup.py checks that both hand Hydra the same arguments). The result
reads like `subprocess.run`'s (returncode, stdout, stderr), an unexpected exception's traceback
in stderr as a process would print it, so a test asserts the same either way. What reaches the
file descriptors 1 and 2 meanwhile (a handler bound to the real stderr, C code) is added to
stdout/stderr: a "one line on stderr" check still sees everything the command wrote. Not seen:
what a fresh process prints while importing (the worker imported those modules before).

Stay in a subprocess: signals, process liveness, exit codes seen across processes, sweeps with a
process launcher, the wheel, start-up cost and imports (tests/integration/test_startup.py), and
the one line that is a whole process's stderr (tests/integration/test_one_line_failures.py).
A test that needs a process but not a fresh interpreter forks one (tests/hev_zygote.py, `HEV_FAST`).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import traceback
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def _fd_capture():
    """Point fds 1 and 2 at temporary files for the block; yields a dict filled with their text."""
    got: dict[str, str] = {}
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        for stream in (sys.stdout, sys.stderr, sys.__stdout__, sys.__stderr__):
            stream.flush()
        saved = os.dup(1), os.dup(2)
        os.dup2(out.fileno(), 1)
        os.dup2(err.fileno(), 2)
        try:
            yield got
        finally:
            for stream in (sys.__stdout__, sys.__stderr__):
                stream.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            for name, f in (("stdout", out), ("stderr", err)):
                f.seek(0)
                got[name] = f.read().decode(errors="replace")


def run_hev(*args, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    """`hev *args` from `cwd`; `env` (as for subprocess.run: the whole environment) is set for the
    command's duration and the previous one restored, as are the working directory, sys.argv and the
    SIGTERM/SIGINT handlers."""
    from typer.testing import CliRunner

    from hevems_cli.cli import app

    argv = [str(a) for a in args]
    old_cwd, old_argv, old_env = os.getcwd(), list(sys.argv), dict(os.environ)
    old_handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        os.chdir(cwd)
        if env is not None:
            os.environ.clear()
            os.environ.update(env)
        with _fd_capture() as fds:
            res = CliRunner().invoke(app, argv)
    finally:
        os.chdir(old_cwd)
        sys.argv[:] = old_argv
        for sig, handler in old_handlers.items():  # a later test's child inherits an ignored signal
            signal.signal(sig, handler)
        if env is not None:
            os.environ.clear()
            os.environ.update(old_env)
    stdout, stderr = res.stdout + fds["stdout"], res.stderr + fds["stderr"]
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        stderr += "Traceback (most recent call last):\n" + "".join(traceback.format_tb(res.exc_info[2]))
        stderr += f"{type(res.exception).__name__}: {res.exception}\n"
    return subprocess.CompletedProcess(["hev", *argv], res.exit_code, stdout, stderr)
