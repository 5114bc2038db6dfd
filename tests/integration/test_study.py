"""Cross-validated studies and hyper-parameter search on a tiny catalog (tests/tiny_catalog.py:
50 s trips, 2 folds, 2-episode trainings), in-process with the basic launcher (the study and the
search use no launcher-specific code: Hydra's sweep settings and its Launcher API only).

- `hev train -m split=... split.fold=0,1` then `hev eval -m study=kfold3 split.fold=0,1`: each fold's
  eval scores the policy trained on that fold (its train run's split tag), on trips no training run
  of that fold saw; the study report has one run per fold for every method.
- `hev train -m hydra/sweeper=optuna` (skipped without optuna): every trial is a child run of the
  sweep's parent, and running the search again with a larger n_trials continues the same study."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd
import pytest

from hevems_cli.tracking.sweep import PARENT_FILE
from tests.inprocess import run_hev
from tests.tiny_catalog import make_catalog, split_args

pytestmark = pytest.mark.xdist_group("study")

TRAIN = ["hydra/launcher=basic", "train.episodes=2", "train.num_envs=2", "train.plots=false",
         "agent.learning_starts=8", "dp.soc_step=0.002", "dp.pe_step_w=1000", "train.soc_correction_points=3"]
EVAL = ["hydra/launcher=basic", "eval.dp.soc_step=0.002", "eval.dp.pe_step_w=1000", "eval.curve_min_points=5",
        "eval.plots=false", "sdp.soc_step=0.01", "sdp.pe_step_w=2000", "sdp.tol_g=0.5", "sdp.progress=false"]


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    root = tmp_path_factory.mktemp("study")
    make_catalog(root / "cat")
    env = dict(os.environ, MLFLOW_TRACKING_URI=f"sqlite:///{root}/mlflow.db", HEV_NO_PROGRESS="1")
    return root, env


def _client(root: Path):
    from hevems_cli.tracking import client

    return client(f"sqlite:///{root}/mlflow.db")


def _sweep_dir(root: Path, stage: str, before: set[Path]) -> Path:
    (new,) = set((root / "multirun" / stage).iterdir()) - before
    return new


def _dirs(root: Path, stage: str) -> set[Path]:
    d = root / "multirun" / stage
    return set(d.iterdir()) if d.exists() else set()


def test_study_scores_each_fold_on_its_own_held_out_trips(work):
    root, env = work
    split = split_args(root / "cat")
    res = run_hev("train", "-m", *TRAIN, *split, "split.fold=0,1", cwd=root, env=env)
    assert res.returncode == 0, res.stderr[-2000:]
    before = _dirs(root, "eval")
    res = run_hev("eval", "-m", "study=kfold3", "split.fold=0,1", *EVAL, *split, cwd=root, env=env)
    assert res.returncode == 0, res.stderr[-2000:]
    sweep = _sweep_dir(root, "eval", before)
    mc = _client(root)
    for job in ("0", "1"):
        s = json.loads((sweep / job / "summary.json").read_text())
        (run_id,) = s["policies"].values()  # the one policy of this fold (ddpg_expert, seed 0)
        train_run = mc.get_run(run_id)
        assert train_run.data.tags["hev.split"] == s["split"]  # trained on the same fold
        assert f"fold{s['fold']}" in s["split"]
        trained_on = set(train_run.data.tags["hev.training_cycles"].split(","))
        assert trained_on and not trained_on & set(s["held_out_trips"])
        held = {t.split("_")[1] for t in s["held_out_trips"]}
        assert held == set(s["held_out_households"]) and not held & {t.split("_")[1] for t in trained_on}
        rows = pd.read_csv(sweep / job / "fold_trips.csv")
        assert set(rows["trip"]) == set(s["held_out_trips"])
    table = pd.read_csv(sweep / "study.csv")
    assert set(table["method"]) == {"dp", "rule", "ecms", "sdp", "ddpg_expert"}
    assert (table["runs"] == 2).all() and (table["folds"] == 2).all()  # one run per fold and method
    dp = table.set_index("method").loc["dp"]
    assert dp["pct_of_dp_median"] == pytest.approx(100.0) and dp["pct_of_dp_spread"] == pytest.approx(0.0)
    assert (table["pct_of_dp_worst"] <= table["pct_of_dp_median"] + 1e-9).all()
    assert (sweep / "study.md").exists() and (sweep / "study.png").stat().st_size > 0


def _search(root: Path, env: dict, n_trials: int):
    before = _dirs(root, "train")
    res = run_hev("train", "-m", *TRAIN, *split_args(root / "cat"), "split.fold=0", "hydra/sweeper=optuna",
                  f"hydra.sweeper.n_trials={n_trials}", "hydra.sweeper.n_jobs=2", "train.held_out_eval=true",
                  "optimized_metric=held_out.median_cost_total", "agent.lr_actor=tag(log,interval(1e-4,1e-2))",
                  cwd=root, env=env)
    assert res.returncode == 0, res.stderr[-2000:]
    return _sweep_dir(root, "train", before), res


def test_search_trials_are_child_runs_and_the_study_resumes(work):
    optuna = pytest.importorskip("optuna", reason="hyper-parameter search needs the [search] extra (optuna)")
    root, env = work
    sweep, _ = _search(root, env, 2)
    storage = f"sqlite:///{root}/optuna.db"  # next to the MLflow store
    (summary,) = optuna.get_all_study_summaries(storage)
    study = optuna.load_study(study_name=summary.study_name, storage=storage)
    assert [t.state.name for t in study.trials] == ["COMPLETE", "COMPLETE"]
    parent = (sweep / PARENT_FILE).read_text().strip()
    mc = _client(root)
    parents = set()
    for t in study.trials:
        run = mc.get_run(t.user_attrs["mlflow_run_id"])
        parents.add(run.data.tags.get("mlflow.parentRunId"))
        assert run.data.metrics["held_out.median_cost_total"] == pytest.approx(t.value)  # the objective
        assert float(run.data.params["agent.lr_actor"]) == pytest.approx(t.params["agent.lr_actor"])  # the trial's
    (parent_id,) = parents
    assert parent_id == parent
    assert mc.get_run(parent_id).info.status == "FINISHED"
    sweep2, res = _search(root, env, 3)  # the same search again, one more trial: continues the study
    assert "2 of 3 trials done" in res.stdout
    study = optuna.load_study(study_name=summary.study_name, storage=storage)
    assert [t.number for t in study.trials] == [0, 1, 2] and study.trials[2].state.name == "COMPLETE"
    assert (sweep2 / "2" / "summary.json").exists()  # the job is named by its trial number
    assert (sweep2 / "optimization_results.yaml").exists()
