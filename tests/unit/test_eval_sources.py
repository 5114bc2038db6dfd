"""Which policies `hev eval` picks: run ids, paths, and by default the latest FINISHED train run of
each agent, in a temporary tracking store laid out as `hev train` leaves it."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from hevems_cli.errors import HevError
from hevems_cli.evaluation.sources import resolve_sources

# one xdist worker runs this file: its module fixture is built once (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("eval_sources")


def _policy(folder, agent):
    (folder / "policy").mkdir(parents=True)
    (folder / "policy" / "policy.json").write_text(json.dumps({"format": 1, "agent": agent}))
    (folder / "policy" / "actor.pt").write_bytes(b"")
    (folder / "summary.json").write_text(json.dumps({"agent": agent, "episodes": 12, "train_wall_s": 34.5,
                                                     "training_cycles": "cycle1", "episodes_to_5pct": None}))
    return folder


def _train_run(client, exp_id, folder, agent, status="FINISHED", rewards=(-900.0, -700.0, -600.0)):
    run = client.create_run(exp_id, tags={"hev.stage": "train", "hev.agent": agent,
                                          "hev.output_dir": str(folder), "hev.training_cycles": "cycle1"})
    rid = run.info.run_id
    from mlflow.entities import Metric

    now = int(time.time() * 1000)
    client.log_batch(rid, metrics=[Metric("train/total_reward", r, now, i + 1) for i, r in enumerate(rewards)]
                     + [Metric("episodes", 12.0, now, 0), Metric("train_wall_s", 34.5, now, 0)])
    client.set_terminated(rid, status)
    time.sleep(0.01)  # distinct start times
    return rid


@pytest.fixture(scope="module")
def _db(tmp_path_factory):
    """One SQLite store for the module (creating one costs seconds); one experiment per test."""
    from mlflow.tracking import MlflowClient

    d = tmp_path_factory.mktemp("store")
    return MlflowClient(tracking_uri=f"sqlite:///{d / 'mlflow.db'}"), d


@pytest.fixture
def store(_db, tmp_path, request):
    client, d = _db
    name = f"hev-train-{request.node.name}"
    exp = client.create_experiment(name, artifact_location=(d / "art").as_uri())
    return client, exp, tmp_path, name


def test_default_is_the_latest_finished_run_of_each_agent(store):
    client, exp, wd, name = store
    old = _train_run(client, exp, _policy(wd / "a1", "ddpg"), "ddpg")
    new = _train_run(client, exp, _policy(wd / "a2", "ddpg"), "ddpg", rewards=(-800.0, -500.0))
    _train_run(client, exp, _policy(wd / "a3", "ddpg"), "ddpg", status="FAILED")  # newest, but failed
    dql = _train_run(client, exp, _policy(wd / "b1", "dql"), "dql")
    client.create_run(exp, tags={"hev.stage": "train"})  # a sweep's parent run: no agent
    srcs = resolve_sources([], client, name)
    by = {s.name: s for s in srcs}
    assert set(by) == {"ddpg", "dql"}
    assert by["ddpg"].run_id == new != old and by["dql"].run_id == dql
    assert by["ddpg"].ref == str(wd / "a2" / "policy")
    assert by["ddpg"].episodes == 12 and by["ddpg"].train_wall_s == 34.5 and by["ddpg"].train_cycle == "cycle1"
    ep, r = by["ddpg"].reward_curve
    assert list(ep) == [1.0, 2.0] and list(r) == [-800.0, -500.0]
    assert "episodes_to_5pct" in by["ddpg"].info and by["ddpg"].info["episodes_to_5pct"] is None
    only = resolve_sources([], client, name, agents=["dql"])
    assert [s.name for s in only] == ["dql"]


def test_named_runs_and_paths_get_unique_names(store):
    client, exp, wd, name = store
    r1 = _train_run(client, exp, _policy(wd / "a1", "ddpg"), "ddpg")
    r2 = _train_run(client, exp, _policy(wd / "a2", "ddpg"), "ddpg")
    srcs = resolve_sources([r1, r2, str(_policy(wd / "c", "dql") / "policy" / "actor.pt")], client, name)
    assert [s.name for s in srcs] == [f"ddpg-{r1[:8]}", f"ddpg-{r2[:8]}", "dql"]
    assert srcs[2].ref == str(wd / "c" / "policy") and srcs[2].episodes == 12


def test_learning_curve_file_when_the_store_has_none(store):
    import pandas as pd

    client, _, wd, name = store
    d = _policy(wd / "p", "ddpg_expert")
    pd.DataFrame({"episode": [1, 1, 2, 2], "cycle": ["a", "b", "a", "b"],
                  "total_reward": [-1.0, -2.0, -3.0, -4.0]}).to_csv(d / "learning_curve.csv", index=False)
    (src,) = resolve_sources([str(d)], client, name)
    ep, r = src.reward_curve  # two training cycles: the episode's total over both
    assert list(ep) == [1.0, 2.0] and np.allclose(r, [-3.0, -7.0])


@pytest.mark.parametrize("spec, msg", [("nowhere/at/all", "neither an existing path nor an MLflow run id"),
                                       ("0" * 32, "no run"), ])
def test_bad_sources_fail_in_one_line(store, spec, msg):
    client, _, _, name = store
    with pytest.raises(HevError, match=msg):
        resolve_sources([spec], client, name)


def test_a_folder_without_a_policy_and_a_non_train_run(store):
    client, exp, wd, name = store
    (wd / "empty").mkdir()
    with pytest.raises(HevError, match="holds no policy"):
        resolve_sources([str(wd / "empty")], client, name)
    other = client.create_run(client.create_experiment(name + "-dp"), tags={"hev.stage": "dp"}).info.run_id
    with pytest.raises(HevError, match="not a train run"):
        resolve_sources([other], client, name)


def test_resolve_run_from_a_file_a_folder_a_run_and_an_emptied_output_dir(store):
    from hevems_cli.tracking import resolve_run

    client, exp, wd, _ = store
    folder = _policy(wd / "r", "ddpg")
    rid = _train_run(client, exp, folder, "ddpg")
    client.log_artifacts(rid, str(folder / "policy"), "policy")
    assert resolve_run(folder / "policy" / "actor.pt", "policy") == folder / "policy"  # a file in it
    assert resolve_run(folder, "policy") == folder / "policy"
    assert resolve_run(rid, "policy", client.tracking_uri) == folder / "policy"  # still on this machine
    for f in (folder / "policy").iterdir():
        f.unlink()
    got = resolve_run(rid, "policy", client.tracking_uri)  # an emptied folder: the store's copy
    assert got != folder / "policy" and json.loads((got / "policy.json").read_text())["agent"] == "ddpg"
    with pytest.raises(HevError, match="no policy.json in that folder"):  # it was removed above
        resolve_run(wd / "r" / "summary.json", "policy.json")


def test_a_policy_named_like_a_baseline_is_renamed(store):
    from hevems_cli.evaluation.baselines import BASELINES
    from hevems_cli.evaluation.figures import colours

    client, _, wd, name = store
    (src,) = resolve_sources([str(_policy(wd / "x", "rule"))], client, name)
    assert src.name == "rule-x" and src.agent == "rule"
    # each baseline keeps its registry colour, policies take the cycle in turn
    col = colours([*BASELINES, "ddpg"])
    assert all(col[b.name] == b.colour for b in BASELINES.values()) and col["ddpg"] == "tab:blue"
