"""SIGTERM/SIGINT as `StageInterrupted`, raised at once or, inside `deferred()`, at a safe point.

The stage runner's signal handler calls `deliver`. Code whose state would be torn by an
exception in the middle of a step (a training round: replay, optimiser and RNG half-advanced)
runs inside `deferred()` and calls `raise_pending()` where its state is whole, so a scheduler's
SIGTERM ends in a checkpoint that resumes exactly. A second signal while one is pending is
raised at once (a user pressing Ctrl-C twice does not wait for the round), unless it comes within
`DUPLICATE_S` of the first: Ctrl-C reaches a sweep's job processes from the terminal and again
from the launcher, which forwards it; that is one request to stop, not two.

`shielded()` is a block no signal interrupts: a call into the tracking store. A SIGTERM raised
inside SQLite's `executemany` (a metric batch) left that connection's write lock held, so the
KILLED status that followed waited on it and failed ("database is locked"). The signal is
raised as the block ends, unless an enclosing `deferred()` takes it at its own safe point.

`received()` tells whether this process has had a signal at all: a sweep's job process that
had one starts no further job.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager

from hevems_cli.errors import StageInterrupted

DUPLICATE_S = 1.0
_depth = 0
_pending: int | None = None
_pending_since = 0.0
_received = False


def deliver(signum: int) -> None:
    global _pending, _pending_since, _received
    _received = True
    if _depth and _pending is None:
        _pending, _pending_since = signum, time.monotonic()
        return
    if _pending is not None and time.monotonic() - _pending_since < DUPLICATE_S:
        return  # the same request once more (terminal and launcher): still stop at the safe point
    _pending = None
    raise StageInterrupted(signum)


def received() -> bool:
    return _received


@contextmanager
def deferred() -> Iterator[None]:
    global _depth
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1


@contextmanager
def shielded() -> Iterator[None]:
    with deferred():
        yield
    check()


def check() -> None:
    """Raise a pending signal here, unless an enclosing `deferred()` takes it at its safe point."""
    if not _depth:
        raise_pending()


def raise_pending() -> None:
    global _pending
    if _pending is not None:
        signum, _pending = _pending, None
        raise StageInterrupted(signum)


def pending() -> int | None:
    return _pending
