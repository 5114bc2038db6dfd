"""`hev ARGS` started by a test, forked from the worker's zygote when one serves (tests/hev_zygote.py).

Run as `python -I -S tests/hev_fast.py ARGS` (`tests.hev_zygote.HEV_FAST`), or with `--python -c
CODE ARGS` for `python -c CODE ARGS` (`PYTHON_C_FAST`): no site, nothing but
the standard library, so this process starts in milliseconds. It hands its working directory, its
environment and its stdin/stdout/stderr to the zygote named by $HEV_TEST_ZYGOTE, which forks a `hev`
process that already holds the imports; this process then stands for it: a SIGINT, SIGTERM, SIGHUP,
SIGQUIT, SIGUSR1 or SIGUSR2 sent here is passed on, and this process ends as the `hev` process
ended (its exit code, or the same signal). If it is killed (SIGKILL), the zygote kills the `hev`
process too. Where no zygote serves, or it declines the environment, this process becomes the
real `hev` (exec), so the caller sees a fresh process either way.
"""

import json
import os
import signal
import socket
import struct
import sys

FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1, signal.SIGUSR2)


def _real_hev(args: list[str]) -> None:
    if args[:1] == ["--python"]:
        os.execv(sys.executable, [sys.executable, *args[1:]])
    hev = os.path.join(os.path.dirname(sys.executable), "hev")
    os.execv(hev, [hev, *args])


def _recv_line(conn: socket.socket, buf: bytearray) -> str | None:
    while b"\n" not in buf:
        chunk = conn.recv(4096)
        if not chunk:
            return None
        buf.extend(chunk)
    line, _, rest = bytes(buf).partition(b"\n")
    buf[:] = rest
    return line.decode()


def main(args: list[str]) -> None:
    path = os.environ.get("HEV_TEST_ZYGOTE")
    if not path:
        _real_hev(args)
    conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    try:
        conn.connect(path)
    except OSError:
        _real_hev(args)
    request = json.dumps({"args": args, "cwd": os.getcwd(), "env": dict(os.environ)}).encode()
    socket.send_fds(conn, [struct.pack("!I", len(request)) + request], [0, 1, 2])
    buf = bytearray()
    reply = _recv_line(conn, buf)
    if reply is None or not reply.startswith("pid "):  # declined (an environment it cannot serve)
        conn.close()
        _real_hev(args)
    pid = int(reply.split()[1])

    def forward(signum, _frame):
        try:
            os.kill(pid, signum)
        except ProcessLookupError:  # it ended meanwhile: its status is on the way
            pass

    for sig in FORWARDED:
        signal.signal(sig, forward)
    status = _recv_line(conn, buf)  # a forwarded signal does not interrupt it (PEP 475)
    if status is None:  # the zygote went away: the `hev` process with it
        sys.exit(1)
    kind, value = status.split()
    if kind == "signal":
        sig = int(value)
        signal.signal(sig, signal.SIG_DFL)
        os.kill(os.getpid(), sig)
    os._exit(int(value))


if __name__ == "__main__":
    main(sys.argv[1:])
