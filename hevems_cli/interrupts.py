"""SIGTERM/SIGINT as `StageInterrupted`, raised at once or, inside `deferred()`, at a safe point.

The stage runner's signal handler calls `deliver`. Code whose state would be torn by an
exception in the middle of a step (a training round: replay, optimiser and RNG half-advanced)
runs inside `deferred()` and calls `raise_pending()` where its state is whole, so a scheduler's
SIGTERM ends in a checkpoint that resumes exactly. A second signal while one is pending is
raised at once (a user pressing Ctrl-C twice does not wait for the round).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from hevems_cli.errors import StageInterrupted

_depth = 0
_pending: int | None = None


def deliver(signum: int) -> None:
    global _pending
    if _depth and _pending is None:
        _pending = signum
        return
    _pending = None
    raise StageInterrupted(signum)


@contextmanager
def deferred() -> Iterator[None]:
    global _depth
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1


def raise_pending() -> None:
    global _pending
    if _pending is not None:
        signum, _pending = _pending, None
        raise StageInterrupted(signum)


def pending() -> int | None:
    return _pending
