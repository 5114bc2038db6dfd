"""What a hyper-parameter search needs from a stage, without the optimiser (docs/train.md,
"Hyper-parameter search"): lightning-hydra-template's `optimized_metric` pattern. A stage's task
function returns its summary; `metric_value` reads the configured key from it (the trial's
objective), `metric_direction` says whether it is minimised or maximised, and `default_storage`
puts the search's study (Optuna's SQLite file) next to the MLflow store, so a second invocation of
the same search continues it."""

from __future__ import annotations

import math
from pathlib import Path

from hevems_cli.errors import HevError

# the direction of each known objective (hydra.sweeper.direction=null: inferred from here)
DIRECTIONS = {"pct_of_dp": "maximize", "cost_total": "minimize", "cost_pct_of_dp": "maximize",
              "gap_to_dp_pct": "minimize", "fuel_corrected_g": "minimize"}


def metric_value(summary, name: str | None) -> float:
    """The objective `name` (a key of the summary, e.g. held_out.median_cost_total) as a float; a
    one-line error naming the key when the summary lacks it (a finished job without it is a
    misconfigured search, not a bad trial). NaN stays NaN (the trial is then failed)."""
    if not name:
        raise HevError("optimized_metric: not set; a search needs the summary key it optimises "
                       "(e.g. optimized_metric=held_out.median_cost_total)")
    if not isinstance(summary, dict):
        raise HevError(f"optimized_metric={name}: the job returned {type(summary).__name__}, not a summary")
    if name not in summary:
        near = sorted(k for k in summary if k.split(".")[0] == name.split(".")[0])[:6]
        hint = f" (its keys like it: {', '.join(near)})" if near else " (train.held_out_eval=true and a split give held_out.*)"
        raise HevError(f"optimized_metric={name}: not in the job's summary{hint}")
    value = summary[name]
    try:
        return float(value) if value is not None else math.nan
    except (TypeError, ValueError) as exc:
        raise HevError(f"optimized_metric={name}: {value!r} is not a number") from exc


def metric_direction(name: str, direction: str | None) -> str:
    """`direction` when given (minimize | maximize), else the one of the metric's last part."""
    if direction is not None:
        if direction not in ("minimize", "maximize"):
            raise HevError(f"hydra.sweeper.direction: {direction!r} is not minimize or maximize")
        return direction
    tail = name.rsplit(".", 1)[-1]
    for key, d in sorted(DIRECTIONS.items(), key=lambda kv: -len(kv[0])):
        if tail.endswith(key):
            return d
    raise HevError(f"hydra.sweeper.direction: cannot infer it for optimized_metric={name}; set minimize or maximize")


def default_storage(tracking_uri: str) -> str:
    """sqlite:///DIR/optuna.db beside a SQLite MLflow store (DIR of mlflow.db); beside the working
    directory's mlflow.db for any other store (an MLflow server keeps no file here)."""
    if tracking_uri.startswith("sqlite:///"):
        return f"sqlite:///{Path(tracking_uri[len('sqlite:///'):]).absolute().parent / 'optuna.db'}"
    return f"sqlite:///{Path('optuna.db').absolute()}"
