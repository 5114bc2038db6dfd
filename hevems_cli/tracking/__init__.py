"""MLflow tracking, one helper for every stage; one job per module:

- `store`: the store's URI, `client()` (the one place an `MlflowClient` is made), the probes
  (`check_store`), experiment ids, `resolve_run`, `running_runs`;
- `liveness`: whether the process behind a run lives (all of the project's /proc reading);
- `run`: `StageRun`, the run a stage logs into, and what every run logs (`flatten`, `run_tags`);
- `stage`: `stage_run`, the run one stage job gets (none, sync, or background);
- `sweep`: the Hydra multirun callbacks (`MultirunParentCallback`, `SweepOutcome`) and the closing
  of a sweep's runs (`finish_parent`, `close_abandoned_sweep`);
- `journal`: `tracking.mode=background`'s `JournalRun`, its recorder and the pending journals.

The public names are re-exported here (`from hevems_cli import tracking; tracking.client()`).
mlflow itself is imported on first use only (docs/ARCHITECTURE.md, start-up): importing this
package loads no mlflow.
"""

from hevems_cli.tracking.journal import (
    JOURNAL,
    JournalRun,
    pending_dir,
    pending_journals,
    read_journal,
    record_journal,
    record_pending,
    spawn_recorder,
    wait_recorded,
)
from hevems_cli.tracking.liveness import process_state, process_tags
from hevems_cli.tracking.run import StageRun, flatten
from hevems_cli.tracking.stage import stage_run
from hevems_cli.tracking.store import (
    check_store,
    client,
    experiment_id,
    resolve_run,
    running_runs,
    tracking_uri,
)
from hevems_cli.tracking.sweep import (
    PARENT_FILE,
    MultirunParentCallback,
    SweepOutcome,
    close_abandoned_sweep,
    finish_parent,
)

__all__ = [
    "JOURNAL", "PARENT_FILE", "JournalRun", "MultirunParentCallback", "StageRun", "SweepOutcome",
    "check_store", "client", "close_abandoned_sweep", "experiment_id", "finish_parent", "flatten",
    "pending_dir", "pending_journals", "process_state", "process_tags", "read_journal", "record_journal",
    "record_pending", "resolve_run", "running_runs", "spawn_recorder", "stage_run", "tracking_uri",
    "wait_recorded",
]
