"""`python -m hevems_cli.recorder JOURNAL`: the detached recorder of a background-tracked stage.

Logs the journal to MLflow (`tracking.record_journal`), then any other pending journal of the same
store whose recorder died, so that the next stage records what a killed one left behind.
Exit 0, or 1 when the journal could not be recorded (it stays pending for `hev runs --repair`).
"""

from __future__ import annotations

import sys
from pathlib import Path

from hevems_cli import gc_start, tracking
from hevems_cli.errors import HevError


def main(argv: list[str]) -> int:
    journal = Path(argv[0])
    # MLflow's import and its store's start-up are most of a recorder: the cyclic collector is
    # paused for them, and for the one journal they serve (hevems_cli/gc_start.py)
    gc_start.pause()
    try:
        run_id = tracking.record_journal(journal)
        print(f"recorded {journal} as run {run_id}" if run_id else f"{journal}: another recorder holds it")
        gc_start.settle()
        store = tracking.read_journal(journal)["store"]
        for other, result in tracking.record_pending(store):
            print(f"recorded {other} left behind: {result}")
    except HevError as exc:
        print(f"hev recorder: error: {exc}; `hev runs --repair` records it later", file=sys.stderr)
        return 1
    finally:
        gc_start.resume()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
