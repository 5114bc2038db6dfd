"""A zygote per pytest worker: one process that imports what `hev` imports, once, and forks a `hev`
process for each command a test starts through `HEV_FAST` (tests/hev_fast.py), and a `python -c`
interpreter for each script a test starts through `PYTHON_C_FAST`.

Why: a fresh `hev` process spends 4-9 s of CPU importing MLflow (and configuring its SQLAlchemy
store), torch, numba, pandas and Hydra before it does anything (docs/ARCHITECTURE.md, "What a hev
process costs"), and the suite starts over a hundred of them on 2 cores. A forked one starts with
those modules imported; it is still a process of its own, with its own pid, exit status, signals,
stdin/stdout/stderr, working directory and environment.

What a forked `hev` shares with a fresh one: everything a test can see from outside, and the
interpreter state after importing those modules (the zygote runs no `hev` code, starts no Python
thread and opens no store before it forks; the allocator threads that importing pandas and pyarrow
starts in any process are native and fork-aware, as for multiprocessing's `fork`). The zygote also
loads the package's numba kernels from numba's on-disk cache (`load_cached_kernels`: nothing is
compiled, and the `parallel=True` kernels are left to the child, whose threading layer must not be
started before a fork), which a fresh process does on each kernel's first call. What differs,
and so stays with a fresh process (`HEV`):
- imports: what a process imports, and what importing costs (tests/integration/test_startup.py);
- a process group or session of its own (`start_new_session`, `os.killpg`), resource limits and
  `preexec_fn`: they reach the small `hev_fast` process, not the forked `hev`;
- the pid: `Popen.pid` is that of `hev_fast`, which stands for the `hev` process (signals sent to it
  are passed on; SIGKILL ends both). A test that reads the stage's own pid (`hev runs`, liveness),
  or kills it and looks at what is left within milliseconds, uses `HEV`;
- an environment whose import-time variables (PYTHON*, NUMBA_*, OMP_*, MPL*, locale, ...) differ
  from the worker's: the zygote declines it and `hev_fast` execs the real `hev`.

`start(tmp)` starts the zygote of this process; tests/integration/conftest.py does it once per
worker (the `hev_zygote` session fixture) and sets $HEV_TEST_ZYGOTE, which `hev_fast` reads. The zygote ends
with its worker.
"""

from __future__ import annotations

import atexit
import gc
import json
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
import types
from pathlib import Path

TESTS = Path(__file__).resolve().parent
HEV_FAST = [sys.executable, "-I", "-S", str(TESTS / "hev_fast.py")]
PYTHON_C_FAST = [*HEV_FAST, "--python", "-c"]  # `python -c CODE ARGS`, forked the same way
HEV_SCRIPT = str(Path(sys.executable).with_name("hev"))
ENV_VAR = "HEV_TEST_ZYGOTE"

# read when a module is imported or a runtime first starts: an environment that differs in any of
# them gets a fresh process
IMPORT_TIME_PREFIXES = ("PYTHON", "NUMBA_", "OMP_", "KMP_", "GOMP_", "MKL_", "OPENBLAS_", "NUMEXPR_",
                        "VECLIB_", "TORCH", "CUDA", "MPL", "LANG", "LC_", "HOME", "TMPDIR", "XDG_")

# what the stages import at start-up (a stage imports the rest when it runs)
PREIMPORTS = ("hevems_cli.cli", "hevems_pipelines.runner", "hevems_pipelines.train", "hevems_pipelines.dp",
              "hevems_pipelines.eval", "hevems_pipelines.simulate", "hevems_pipelines.ingest",
              "hevems_pipelines.sdp", "mlflow.tracking", "mlflow.store.tracking.sqlalchemy_store", "torch",
              "numba", "pandas", "pyarrow.parquet", "hydra", "matplotlib")


def import_time_env(env: dict) -> dict:
    return {k: v for k, v in env.items() if k.startswith(IMPORT_TIME_PREFIXES)}


def start(tmp: Path) -> subprocess.Popen:
    """The zygote of this process, serving on a socket in `tmp`; returns once it accepts."""
    path = tmp / "zygote.sock"
    if len(str(path)) > 100:  # a socket's path holds 108 bytes at most
        path = Path(tempfile.mkdtemp(prefix="hevz-")) / "zygote.sock"
    with open(tmp / "zygote.log", "ab") as log:
        proc = subprocess.Popen([sys.executable, __file__, str(path)], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=log, env=dict(os.environ))
    deadline = time.monotonic() + 120
    while not path.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"the hev zygote did not start: {(tmp / 'zygote.log').read_text()[-2000:]}")
        time.sleep(0.05)
    os.environ[ENV_VAR] = str(path)
    return proc


# --- the zygote ----------------------------------------------------------------------------------

def _preimport() -> dict:
    """Import PREIMPORTS; returns the variables those imports set (a fresh process has them too)."""
    import importlib

    before = dict(os.environ)
    for name in PREIMPORTS:
        importlib.import_module(name)
    from sqlalchemy.orm import configure_mappers

    configure_mappers()  # MLflow's store does this on first use: ~1.4 s of CPU
    load_cached_kernels()
    assert threading.active_count() == 1, f"a thread started at import: {threading.enumerate()}"
    return {k: v for k, v in os.environ.items() if before.get(k) != v}


def load_cached_kernels() -> int:
    """Load every signature numba's on-disk cache holds for the package's cached kernels (those
    tests/numba_warmup.py fills); the number loaded. A fresh process loads a kernel from that cache
    on its first call of each signature, and each forked `hev` paid that again for each kernel its
    stage calls (measured: about 0.45 CPU-s a forked stage; loading all 60 signatures here costs
    1.0 CPU-s). Only entries whose index key matches the kernel's current code and this machine
    are loaded, so nothing is compiled here; a signature the cache lacks is compiled where it is
    met, as in a fresh process. The `parallel=True` kernels are skipped: loading one starts
    numba's OpenMP threading layer, and a fork after that aborts the child."""
    import importlib
    import importlib.util

    from numba.core.dispatcher import Dispatcher

    spec = importlib.util.spec_from_file_location("_hev_numba_warmup", TESTS / "numba_warmup.py")
    warmup = importlib.util.module_from_spec(spec)  # by path: the repository root stays off sys.path
    spec.loader.exec_module(warmup)
    loaded = 0
    for src in warmup.warmed_sources():
        module = importlib.import_module(".".join(src.relative_to(warmup.ROOT).with_suffix("").parts))
        for kernel in vars(module).values():
            if (not isinstance(kernel, Dispatcher) or kernel.py_func.__module__ != module.__name__
                    or kernel.targetoptions.get("parallel")):
                continue
            index = getattr(kernel._cache, "_cache_file", None)  # None: a kernel without cache=True
            if index is None:
                continue
            codegen = kernel.targetctx.codegen()
            for key in index._load_index():
                if key == kernel._cache._index_key(key[0], codegen):
                    kernel.compile(key[0])
                    loaded += 1
    return loaded


def _read_request(conn: socket.socket) -> tuple[dict, list[int]]:
    data, fds, _flags, _addr = socket.recv_fds(conn, 1 << 16, 3)
    while len(data) < 4 or len(data) < 4 + struct.unpack("!I", data[:4])[0]:
        chunk = conn.recv(1 << 16)
        if not chunk:
            raise ConnectionError("the client went away mid-request")
        data += chunk
    return json.loads(data[4:].decode()), list(fds)


def serve(path: Path) -> None:
    parent = os.getppid()
    set_by_imports = _preimport()
    own_env = import_time_env(os.environ)
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(str(path) + ".tmp")
    listener.listen(64)
    os.rename(str(path) + ".tmp", path)  # the client connects only once this accepts
    clients: dict[socket.socket, int] = {}  # connection -> pid of its `hev`
    gc.freeze()  # fewer copied pages in the children
    while os.getppid() == parent:
        ready, _, _ = select.select([listener, *clients], [], [], 0.05)
        for sock in ready:
            if sock is listener:
                _accept(listener, clients, own_env, set_by_imports)
            elif not sock.recv(1):  # hev_fast ended (killed) before its `hev`: end it too
                _kill(clients.pop(sock))
                sock.close()
        _reap(clients)


def _accept(listener, clients, own_env, set_by_imports) -> None:
    conn, _ = listener.accept()
    try:
        request, fds = _read_request(conn)
    except (OSError, ValueError):
        conn.close()
        return
    # the child's environment is the request's, with what the imports set as defaults (below)
    if import_time_env({**set_by_imports, **request["env"]}) != own_env or len(fds) != 3:
        for fd in fds:
            os.close(fd)
        conn.sendall(b"decline\n")
        conn.close()
        return
    pid = os.fork()
    if pid == 0:
        _child(request, fds, [listener, conn, *clients], set_by_imports)
    for fd in fds:
        os.close(fd)
    conn.sendall(f"pid {pid}\n".encode())
    clients[conn] = pid


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _reap(clients: dict) -> None:
    while True:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        conn = next((c for c, p in clients.items() if p == pid), None)
        if conn is None:  # its client was gone already
            continue
        del clients[conn]
        if os.WIFSIGNALED(status):
            reply = f"signal {os.WTERMSIG(status)}\n"
        else:
            reply = f"exit {os.waitstatus_to_exitcode(status)}\n"
        try:
            conn.sendall(reply.encode())
        except OSError:
            pass
        conn.close()


# --- a forked `hev` --------------------------------------------------------------------------------

def _child(request: dict, fds: list[int], sockets: list, set_by_imports: dict) -> None:
    """Become `hev ARGS` as a fresh process would be, then exit; never returns."""
    code = 1
    try:
        for sock in sockets:
            sock.close()
        _default_signals()
        for target, fd in enumerate(fds):
            os.dup2(fd, target)
            os.close(fd)
        os.chdir(request["cwd"])
        os.environ.clear()
        os.environ.update(request["env"])
        for key, value in set_by_imports.items():
            os.environ.setdefault(key, value)
        main = types.ModuleType("__main__")  # multiprocessing's spawn reads it
        sys.modules["__main__"] = main
        args = request["args"]
        if args[:2] == ["--python", "-c"]:  # as `python -c`: argv[0] '-c', the working directory first
            sys.argv, sys.path[0] = ["-c", *args[3:]], ""
            code = _run_python(lambda: exec(compile(args[2], "<string>", "exec"), main.__dict__))
        else:  # the console script
            sys.argv, sys.path[0] = [HEV_SCRIPT, *args], str(Path(HEV_SCRIPT).parent)
            main.__file__ = HEV_SCRIPT
            code = _run_python(_hev_main)
    finally:
        os._exit(code)


def _default_signals() -> None:
    """The dispositions an interpreter starts with: Ctrl-C raises KeyboardInterrupt, SIGPIPE and
    SIGXFSZ are ignored (errors instead), the rest default; nothing blocked."""
    for sig in signal.valid_signals():
        if sig in (signal.SIGKILL, signal.SIGSTOP):
            continue
        try:
            signal.signal(sig, signal.SIG_DFL)
        except (OSError, ValueError):
            pass
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGPIPE, signal.SIG_IGN)
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_SETMASK, [])


def _hev_main() -> None:
    from hevems_cli.cli import app

    app()


def _run_python(main) -> int:
    """`main()` and the interpreter's ending: exit status, traceback, exit handlers."""
    interrupted = False
    try:
        main()
        code = 0
    except SystemExit as exc:
        code = _exit_code(exc.code)
    except BaseException as exc:  # noqa: BLE001 -- as the interpreter does: a traceback, status 1
        tb = _without_own_frames(exc.__traceback__)
        sys.excepthook(type(exc), exc.with_traceback(tb), tb)
        interrupted, code = isinstance(exc, KeyboardInterrupt), 1
    threading._shutdown()  # what the interpreter does on its way out: join threads,
    atexit._run_exitfuncs()  # then the exit handlers
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    if interrupted:  # an interpreter ended by KeyboardInterrupt dies of SIGINT
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    return code


def _without_own_frames(tb):
    """The traceback from the first frame that is not this file's (the interpreter's own frames
    are not in a fresh process's traceback either)."""
    while tb is not None and tb.tb_frame.f_code.co_filename == __file__:
        tb = tb.tb_next
    return tb


def _exit_code(value) -> int:
    if value is None:
        return 0
    if isinstance(value, int):
        return value & 0xFF
    print(value, file=sys.stderr)
    return 1


if __name__ == "__main__":
    serve(Path(sys.argv[1]))
