"""A signal never lands inside a tracking-store call (hevems_cli/interrupts.py, `shielded`).

Found by tests/integration/test_kill_resume.py: a SIGTERM raised inside SQLite's `executemany` (a
metric batch) left that connection's write lock held, and the KILLED status written next failed
with "database is locked". Here a store stand-in sends the real signal to this process in the
middle of its call, under the stage runner's real handler."""

from __future__ import annotations

import os
import signal

import pytest
from omegaconf import OmegaConf

from hevems_cli import interrupts
from hevems_cli.errors import StageInterrupted
from hevems_cli.tracking import StageRun
from hevems_cli.tracking import stage as stage_module
from hevems_pipelines.runner import interruptible


class SignalledStore:
    """A client whose calls get SIGTERM half-way: `done` lists the calls that ran to their end."""

    def __init__(self):
        self.done: list[str] = []

    def log_batch(self, run_id, **_):
        os.kill(os.getpid(), signal.SIGTERM)  # the handler runs before os.kill returns
        self.done.append("log_batch")

    def set_terminated(self, run_id, status):
        self.done.append(f"set_terminated {status}")


def test_a_signal_during_a_store_call_is_raised_after_the_call_completes():
    store = SignalledStore()
    run = StageRun(store, "run-1")
    with interruptible(), pytest.raises(StageInterrupted) as caught:
        run.log_metrics({"fuel_g": 1.0})
    assert caught.value.signum == signal.SIGTERM
    assert store.done == ["log_batch"]
    assert interrupts.pending() is None


def test_inside_a_training_round_the_signal_waits_for_the_rounds_safe_point():
    store = SignalledStore()
    run = StageRun(store, "run-1")
    with interruptible():
        with interrupts.deferred():
            run.log_metrics({"fuel_g": 1.0})  # not raised here: the round is not whole yet
            assert interrupts.pending() == signal.SIGTERM
            run.set_tags({"after": "1"})  # a later call of the same round runs too
        with pytest.raises(StageInterrupted):
            interrupts.raise_pending()
    assert store.done == ["log_batch", "log_batch"]


class RecordedRun(StageRun):
    def __init__(self):
        super().__init__(None, "run-1")
        self.status: str | None = None

    def finish(self, status: str) -> None:
        self.status = status


def test_a_signal_while_the_run_opens_ends_that_run_killed(monkeypatch):
    opened = RecordedRun()

    def open_run(*_args):
        os.kill(os.getpid(), signal.SIGTERM)  # the store is creating the run
        return opened

    monkeypatch.setattr(stage_module, "_open_run", open_run)
    cfg = OmegaConf.create({"tracking": {"enabled": True, "mode": "sync"}})
    body_ran = False
    with interruptible(), pytest.raises(StageInterrupted):
        with stage_module.stage_run("train", cfg, "out"):
            body_ran = True
    assert opened.status == "KILLED" and not body_ran
