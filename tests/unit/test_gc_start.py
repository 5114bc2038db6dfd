"""The cyclic collector around a stage's start-up (hevems_cli/gc_start.py): paused, then everything
frozen and collecting again; a process that never paused is left alone; `hev` leaves an in-process
caller collecting whether the stage ran or failed."""

from __future__ import annotations

import gc
import weakref

import pytest

from hevems_cli import gc_start
from tests.inprocess import run_hev


class _Node:
    pass


def _cycle() -> weakref.ref:
    """A reference cycle no one else holds: only the cyclic collector frees it."""
    a, b = _Node(), _Node()
    a.other, b.other = b, a
    return weakref.ref(a)


@pytest.fixture
def collector():
    """The collector as the test found it, afterwards (frozen objects stay frozen: harmless)."""
    was = gc.isenabled()
    yield
    gc_start.resume()
    (gc.enable if was else gc.disable)()


def test_a_pause_collects_nothing_and_settle_freezes_what_it_left(collector):
    gc.enable()
    gc_start.pause()
    assert not gc.isenabled()
    during = _cycle()
    for _ in range(3 * gc.get_threshold()[0]):  # allocations that would trigger collections
        _cycle()
    assert during() is not None  # nothing collected while paused
    frozen_before = gc.get_freeze_count()
    gc_start.settle()
    # (the count of frozen objects also falls as frozen objects are freed by their reference counts)
    assert gc.isenabled() and gc.get_freeze_count() > frozen_before + 1000
    # the start-up's garbage is frozen with the survivors (no full collection of the heap to free
    # it); what is allocated from here on is collected as ever
    after = _cycle()
    gc.collect()
    assert during() is not None and after() is None
    frozen = gc.get_freeze_count()
    gc_start.settle()  # a second settle has no pause to end: nothing more is frozen
    assert gc.get_freeze_count() <= frozen and gc.isenabled()


def test_settle_and_resume_without_a_pause_change_nothing(collector):
    for enabled in (True, False):
        (gc.enable if enabled else gc.disable)()
        frozen = gc.get_freeze_count()
        gc_start.settle()
        gc_start.resume()
        assert gc.isenabled() is enabled and gc.get_freeze_count() <= frozen


def test_a_pause_where_the_collector_is_off_leaves_it_off(collector):
    gc.disable()
    gc_start.pause()
    gc_start.settle()
    assert not gc.isenabled()


def test_resume_ends_a_pause_without_freezing(collector):
    gc.enable()
    gc_start.pause()
    frozen = gc.get_freeze_count()
    gc_start.resume()
    assert gc.isenabled() and gc.get_freeze_count() <= frozen


@pytest.mark.parametrize("args", [["simulate", "cycle=nycc", "plots=false", "tracking.enabled=false"],
                                  ["simulate", "cycle=no_such_cycle_anywhere", "tracking.enabled=false"],
                                  ["simulate", "plots=maybe"]], ids=["ran", "failed", "bad-override"])
def test_hev_leaves_an_in_process_caller_collecting(collector, args, tmp_path):
    gc.enable()
    frozen = gc.get_freeze_count()
    res = run_hev(*args, f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    ran = args[1] == "cycle=nycc"
    assert (res.returncode == 0) is ran, res.stderr
    assert gc.isenabled()
    # the run settled the collector before its stage ran (its imports and config frozen); the
    # failures end before that, in the config's check
    assert (gc.get_freeze_count() > frozen) is ran


def test_a_stage_task_unpickled_in_a_job_process_pauses_and_its_end_resumes(collector, monkeypatch):
    import pickle

    from hevems_pipelines.runner import StageTask

    def ends_before_its_run(self, cfg):
        raise RuntimeError("the job ended before its run")

    gc.enable()
    same = pickle.loads(pickle.dumps(StageTask("dp")))  # a copy where it was made: nothing paused
    assert gc.isenabled() and same.stage == "dp"
    task = StageTask("dp")
    task.made_in_pid = -1  # as if made by the launcher's process
    job = pickle.loads(pickle.dumps(task))
    assert not gc.isenabled()  # until the job's run settles it
    monkeypatch.setattr(StageTask, "_job", ends_before_its_run)
    with pytest.raises(RuntimeError, match="ended before its run"):
        job(None)
    assert gc.isenabled()
