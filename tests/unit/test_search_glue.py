"""Our glue of a hyper-parameter search, without Optuna (hevems_cli/search.py): the objective read
from a job's summary (lightning-hydra-template's optimized_metric), its direction, the storage."""

from __future__ import annotations

import math

import pytest

from hevems_cli.errors import HevError
from hevems_cli.search import default_storage, metric_direction, metric_value


def test_the_objective_is_the_summary_key():
    summary = {"held_out.median_cost_total": 41.5, "held_out.median_pct_of_dp": 97.0, "gap_to_dp_pct": None}
    assert metric_value(summary, "held_out.median_cost_total") == 41.5
    assert math.isnan(metric_value(summary, "gap_to_dp_pct"))  # a failed figure fails the trial


@pytest.mark.parametrize(("summary", "name", "match"), [
    ({"held_out.median_cost_total": 1.0}, "held_out.median_pct", "held_out.median_cost_total"),
    ({"fuel_g": 1.0}, "held_out.median_cost_total", "held_out_eval"),
    (None, "held_out.median_cost_total", "NoneType"),
    ({"x": "abc"}, "x", "not a number"),
    ({"x": 1.0}, None, "not set"),
])
def test_a_missing_objective_is_one_line_naming_the_key(summary, name, match):
    with pytest.raises(HevError, match=match):
        metric_value(summary, name)


def test_direction_follows_the_metric_unless_given():
    assert metric_direction("held_out.median_cost_total", None) == "minimize"
    assert metric_direction("held_out.median_pct_of_dp", None) == "maximize"
    assert metric_direction("held_out.worst_pct_of_dp", None) == "maximize"
    assert metric_direction("held_out.median_cost_pct_of_dp", None) == "maximize"  # the longest suffix wins
    assert metric_direction("held_out.median_cost_total", "maximize") == "maximize"
    with pytest.raises(HevError, match="direction"):
        metric_direction("episodes", None)
    with pytest.raises(HevError, match="direction"):
        metric_direction("x", "down")


def test_the_study_lives_next_to_the_mlflow_store(tmp_path):
    assert default_storage(f"sqlite:///{tmp_path}/runs/mlflow.db") == f"sqlite:///{tmp_path}/runs/optuna.db"
