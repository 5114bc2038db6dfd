"""Python's cyclic garbage collector during a stage's start-up: paused while the stage imports its
libraries, composes its config and opens its run, then everything there is frozen, and collecting
again.

Why: a stage process imports torch, MLflow, SQLAlchemy, pandas and matplotlib, about a million
objects that live as long as the process, and the collector's thresholds, which count
allocations, made it scan that growing heap again and again while it was built: 1,400
collections, 8 of them full, 1.2 CPU-s of a 6.7 CPU-s `hev train experiment=smoke`, about as much
of a `hev eval` (measured with `gc.callbacks`); 0.1 s of the 1.6 s of a `hev dp`. Now `settle()`
moves every object there is into the permanent generation (`gc.freeze()`, Python's recipe for a
process that has built its long-lived state), and the stage's own collections scan only what the
stage allocates: 0.12 s of collections in that training, 0.09 s in that evaluation. What the
start-up left as cyclic garbage (about 20,000 objects: the config composition's) is frozen with
the rest rather than freed by a full collection, which would cost 0.5 s. Objects are freed by
their reference counts as ever; only a reference cycle among the frozen objects stays unfreed.

Where: `pause()` by the `hev` command line before it imports the stage layer, and by a stage task
unpickled in a launcher's job process (joblib's, submitit's workers); `settle()` by the stage runner
once the stage's module is imported and its run opened (MLflow imported, for a sync-tracked run),
just before the stage's own work, and before a sweep's launcher starts its jobs; `resume()` when the
command or job ends (one that fails before it settles, a bad override, leaves the collector as it
found it: an in-process caller goes on collecting). The background recorder pauses for MLflow's
start-up and its first journal. A process that never paused (a test, a notebook) is left as it is.
"""

from __future__ import annotations

import gc

_paused = False


def pause() -> None:
    """Stop automatic collections until `settle()` (a no-op when they are off already)."""
    global _paused
    if gc.isenabled():
        gc.disable()
        _paused = True


def resume() -> None:
    """After a `pause()` that no `settle()` ended: collect automatically again, nothing frozen."""
    global _paused
    if _paused:
        _paused = False
        gc.enable()


def settle() -> None:
    """After a `pause()`: freeze every object there is, collect automatically again."""
    global _paused
    if not _paused:
        return
    _paused = False
    gc.freeze()
    gc.enable()
