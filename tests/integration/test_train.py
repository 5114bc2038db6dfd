"""`hev train` end to end: resume equality, determinism, NaN handling, MLflow, policies, sweeps."""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from typer.testing import CliRunner

from hevems_cli.agents import load_policy
from hevems_cli.agents.base import TrainingDivergedError
from hevems_cli.agents.checkpoint import config_dict, flat, learning_differences
from hevems_cli.agents.replay import ReplayBuffer
from hevems_cli.agents.td3 import TD3
from hevems_cli.bench import short_cycle_csv
from hevems_cli.cli import app
from hevems_cli.configs import compose_typed
from hevems_cli.configs.train import (
    ADDED_SINCE_CHECKPOINT_FORMAT_2,
    AGENT_SCHEMAS,
    EnvConfig,
    resume_free_keys,
)
from hevems_cli.cycles import Cycle
from hevems_cli.env.core import VecEnv
from hevems_cli.errors import HevError, StageInterrupted
from hevems_cli.model.api import prepare_steps, rollout
from hevems_cli.model.build import build_powertrain
from hevems_pipelines.runner import interruptible
from hevems_pipelines.train import train
from tests.hev_zygote import HEV_FAST  # a forked `hev` (tests/hev_zygote.py)
from tests.inprocess import run_hev

runner = CliRunner()


def short_cycle(where: Path) -> list[str]:
    """A 209 s cycle (the first hill of Japan 10-15, ending at a standstill): fast DP, fast episodes."""
    return ["cycle=file", f"cycle.path={short_cycle_csv(where)}", "cycle.name=short"]


@pytest.fixture
def small(workdir) -> list[str]:
    return ["experiment=smoke", *short_cycle(workdir), "tracking.enabled=false", "train.plots=false"]


def _compose(overrides: list[str]):
    return compose_typed("train", overrides)


def _weights(out_dir: Path) -> dict:
    return torch.load(out_dir / "policy" / "actor.pt", weights_only=True)


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


AGENT_VARIANTS = {
    "ddpg": ["agent=ddpg", "agent.prioritized=true", "agent.noise=ou"],
    "ddpg_expert": ["agent=ddpg_expert", "agent.bc_weight=1.0"],
    "dql": ["agent=dql", "agent.prioritized=true"],
}


@pytest.mark.parametrize("agent", list(AGENT_VARIANTS))
def test_killed_and_resumed_run_ends_identical_to_an_uninterrupted_one(workdir, small, monkeypatch, agent):
    ov = small + AGENT_VARIANTS[agent] + ["train.episodes=4", "train.num_envs=1", "train.checkpoint_every=2",
                                          "train.eval_every=100", "agent.updates_per_step=0.1"]
    whole = train(_compose(ov), workdir / "whole")

    calls = {"n": 0}
    reset = VecEnv.reset

    def crash_at_episode_4(self, *args):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt("killed")
        return reset(self, *args)

    monkeypatch.setattr(VecEnv, "reset", crash_at_episode_4)
    with pytest.raises(KeyboardInterrupt):
        train(_compose(ov), workdir / "killed")
    monkeypatch.setattr(VecEnv, "reset", reset)
    assert not (workdir / "killed/policy").exists()
    resumed = train(_compose(ov + [f"resume={workdir / 'killed'}"]), workdir / "resumed")
    assert resumed["resumed_from"] and resumed["episodes"] == whole["episodes"] == 4
    assert resumed["updates"] == whole["updates"] > 0
    assert _same(_weights(workdir / "whole"), _weights(workdir / "resumed"))
    a = pd.read_csv(workdir / "whole/learning_curve.csv").drop(columns=["wall_s"])
    b = pd.read_csv(workdir / "resumed/learning_curve.csv").drop(columns=["wall_s"])
    pd.testing.assert_frame_equal(a, b)
    assert resumed["fuel_g"] == whole["fuel_g"]


def test_sigterm_mid_round_checkpoints_at_the_round_end_and_resumes_identically(workdir, small, monkeypatch):
    """A scheduler's SIGTERM arrives in the middle of a round (during a gradient update): the loop
    finishes the round, checkpoints and raises StageInterrupted; resuming from that checkpoint
    ends exactly where an uninterrupted run ends (weights, curve, fuel)."""
    ov = small + ["agent=ddpg", "train.episodes=6", "train.num_envs=2", "train.checkpoint_every=100",
                  "train.eval_every=100", "agent.updates_per_step=0.1"]
    whole = train(_compose(ov), workdir / "whole")
    update = TD3.update
    calls = {"n": 0}

    def update_then_signal(self, *args):
        calls["n"] += 1
        if calls["n"] == 30:  # within the second round (each round stores 2 x 209 transitions)
            os.kill(os.getpid(), signal.SIGTERM)
        return update(self, *args)

    monkeypatch.setattr(TD3, "update", update_then_signal)
    with pytest.raises(StageInterrupted) as exc, interruptible():
        train(_compose(ov), workdir / "killed")
    monkeypatch.setattr(TD3, "update", update)
    assert exc.value.exit_code == 128 + signal.SIGTERM
    episode = torch.load(workdir / "killed/checkpoints/last.pt", weights_only=False)["loop"]["episode"]
    assert episode in (2, 4) and not (workdir / "killed/policy").exists()
    resumed = train(_compose(ov + [f"resume={workdir / 'killed'}"]), workdir / "resumed")
    assert resumed["episodes"] == 6 and resumed["updates"] == whole["updates"]
    assert _same(_weights(workdir / "whole"), _weights(workdir / "resumed"))
    assert resumed["fuel_g"] == whole["fuel_g"]


def test_max_wall_s_stops_with_a_checkpoint_that_resumes_to_the_same_result(workdir, small):
    ov = small + ["agent=ddpg", "train.episodes=4", "train.num_envs=2", "train.checkpoint_every=100"]
    train(_compose(ov), workdir / "whole")
    part = train(_compose(ov + ["train.max_wall_s=0.001"]), workdir / "part")
    assert part["stopped_early"] and part["episodes"] == 2  # one round of 2 envs, then the budget is spent
    assert (workdir / "part/checkpoints/last.pt").exists()
    rest = train(_compose(ov + [f"resume={workdir / 'part'}"]), workdir / "rest")
    assert rest["episodes"] == 4 and not rest["stopped_early"]
    assert _same(_weights(workdir / "whole"), _weights(workdir / "rest"))


def test_same_seed_same_result_and_another_seed_differs(workdir, small):
    ov = small + ["agent=ddpg_expert", "train.episodes=2"]
    a = train(_compose(ov + ["seed=3"]), workdir / "a")
    b = train(_compose(ov + ["seed=3"]), workdir / "b")
    train(_compose(ov + ["seed=4"]), workdir / "c")
    assert _same(_weights(workdir / "a"), _weights(workdir / "b"))
    assert a["fuel_g"] == b["fuel_g"] and a["updates"] == b["updates"]
    assert not _same(_weights(workdir / "a"), _weights(workdir / "c"))


def test_resume_refuses_a_checkpoint_of_another_config(workdir, small):
    train(_compose(small + ["agent=ddpg"]), workdir / "a")
    with pytest.raises(HevError, match="agent.lr_critic"):
        train(_compose(small + ["agent=ddpg", "agent.lr_critic=0.01", f"resume={workdir / 'a'}"]), workdir / "b")
    with pytest.raises(HevError, match="no checkpoints/last.pt"):
        train(_compose(small + ["agent=ddpg", f"resume={workdir}"]), workdir / "c")


def _changed(value):
    """Another value of the same type (what a user could set instead)."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int | float):
        return value + 1
    if isinstance(value, list):
        return [*value, value[-1] if value else "x"]
    if value is None:
        return 7.0
    return f"{value}_other"


def _parent(cfg_d: dict, key: str) -> tuple[dict, str]:
    """The dict holding dotted `key` in a nested config, and the key's last part."""
    *parents, leaf = key.split(".")
    for p in parents:
        cfg_d = cfg_d[p]
    return cfg_d, leaf


@pytest.mark.parametrize("agent", ["ddpg", "ddpg_expert", "dql"])
def test_what_resume_may_change_is_what_the_schema_marks_free(agent):
    """(a) every key the schema marks free may change on resume; (b) every other key is refused,
    checked key by key over the whole flattened config of each agent."""
    cfg = _compose([f"agent={agent}"])
    free = resume_free_keys(cfg)
    assert {"train.episodes", "train.max_wall_s", "resume", "tracking", "dp.cache_dir"} <= free
    assert not free & {"agent.gamma", "agent.lr_critic", "seed", "env.shaping", "train.num_envs", "dp.soc_step"}
    old = config_dict(cfg)
    for key, value in flat(old).items():
        new = json.loads(json.dumps(old))
        node, leaf = _parent(new, key)
        node[leaf] = _changed(value)
        is_free = any(key == f or key.startswith(f + ".") for f in free)
        assert learning_differences(old, new, free) == ([] if is_free else [key]), key


def _without(cfg_d: dict, keys: list[str]) -> dict:
    out = json.loads(json.dumps(cfg_d))
    for key in keys:
        node, leaf = _parent(out, key)
        del node[leaf]
    return out


def test_every_key_added_since_format_2_is_a_schema_key_whose_default_does_what_hev_did_before():
    """The table holds keys of the schema, and each default is the value the table says reproduces
    the run before the key existed (so a default run resumes an old checkpoint). The table is history,
    not a copy of the defaults: were a default to move, the table's value stays (what the old code
    did) and this expectation goes for that key (default runs then refuse those checkpoints, by name)."""
    defaults = {}
    for schema in AGENT_SCHEMAS.values():
        defaults.update({f"agent.{k}": v for k, v in flat(config_dict(schema())).items()})
    defaults.update({f"env.{k}": v for k, v in flat(config_dict(EnvConfig())).items()})  # env.driver, env.sdp
    for key, value in ADDED_SINCE_CHECKPOINT_FORMAT_2.items():
        assert key in defaults, key
        assert defaults[key] == value, key


@pytest.mark.parametrize("agent", ["ddpg", "ddpg_expert", "dql"])
def test_a_checkpoint_written_before_a_key_existed_counts_it_at_the_old_behaviour(agent):
    cfg = _compose([f"agent={agent}"])
    free, new = resume_free_keys(cfg), config_dict(cfg)
    added = [k for k in ADDED_SINCE_CHECKPOINT_FORMAT_2 if k in flat(new)]
    assert "agent.n_step" in added
    old = _without(new, added)
    assert learning_differences(old, new, free) == []
    for key in added:  # a run that sets a new key away from the old behaviour is refused, by name
        changed = json.loads(json.dumps(new))
        node, leaf = _parent(changed, key)
        node[leaf] = _changed(node[leaf])
        assert learning_differences(old, changed, free) == [key], key


def test_a_checkpoint_of_an_older_hev_resumes_to_the_same_result(workdir, small):
    """A checkpoint whose config predates the added keys (removed from it here, as an older hev
    wrote it) resumes, and ends where an uninterrupted run ends."""
    ov = small + ["agent=ddpg_expert", "train.episodes=4", "train.num_envs=2", "train.checkpoint_every=100"]
    train(_compose(ov), workdir / "whole")
    assert train(_compose(ov + ["train.max_wall_s=0.001"]), workdir / "part")["episodes"] == 2
    path = workdir / "part/checkpoints/last.pt"
    ckpt = torch.load(path, weights_only=False)
    ckpt["config"] = _without(ckpt["config"], [k for k in ADDED_SINCE_CHECKPOINT_FORMAT_2
                                               if k in flat(ckpt["config"])])
    torch.save(ckpt, path)
    rest = train(_compose(ov + [f"resume={workdir / 'part'}"]), workdir / "rest")
    assert rest["episodes"] == 4
    assert _same(_weights(workdir / "whole"), _weights(workdir / "rest"))
    with pytest.raises(HevError, match=r"agent.n_step: 1 -> 2"):
        train(_compose(ov + ["agent.n_step=2", f"resume={workdir / 'part'}"]), workdir / "refused")


def test_nan_loss_stops_training_with_a_clear_error(workdir, small, monkeypatch):
    sample = ReplayBuffer.sample

    def poisoned(self, *args, **kwargs):
        batch = sample(self, *args, **kwargs)
        return batch._replace(reward=np.full_like(batch.reward, np.nan))

    monkeypatch.setattr(ReplayBuffer, "sample", poisoned)
    with pytest.raises(TrainingDivergedError, match="critic_loss is nan at episode 1"):
        train(_compose(small + ["agent=dql"]), workdir / "nan")
    # through the CLI: one line, exit code 2, the MLflow run FAILED
    from mlflow.tracking import MlflowClient

    res = runner.invoke(app, ["train", "experiment=smoke", *short_cycle(workdir), "agent=ddpg", "train.plots=false",
                              f"hydra.run.dir={workdir}/cli"])
    assert res.exit_code == 2
    assert "hev train: error: ddpg: critic_loss is nan" in res.output
    client = MlflowClient(tracking_uri=f"sqlite:///{workdir / 'mlflow.db'}")
    exp = client.get_experiment_by_name("hev-train")
    runs = client.search_runs([exp.experiment_id])
    assert [r.info.status for r in runs] == ["FAILED"]


def test_hev_train_cli_tracks_episodes_and_writes_a_loadable_policy(workdir):
    from mlflow.tracking import MlflowClient

    res = runner.invoke(app, ["train", "experiment=smoke", *short_cycle(workdir), "agent=ddpg_expert",
                              "train.episodes=4", "train.log_every=1", f"hydra.run.dir={workdir}/run"])
    assert res.exit_code == 0, res.output
    out = workdir / "run"
    summary = json.loads((out / "summary.json").read_text())
    for key in ("episodes", "wall_s", "updates", "fuel_g", "soc_final", "fuel_corrected_g", "dp_fuel_g",
                "gap_to_dp_pct", "mlflow_run_id", "train_wall_s", "episodes_to_5pct", "episodes_to_3pct"):
        assert key in summary, key
    assert summary["episodes"] == 4
    assert summary["gap_to_dp_pct"] == pytest.approx(
        100 * (summary["fuel_corrected_g"] - summary["dp_fuel_g"]) / summary["dp_fuel_g"])
    for f in ("learning_curve.csv", "learning_curve.png", "policy/actor.pt", "policy/policy.json",
              "checkpoints/last.pt", "trajectory_short.parquet", "soc_short.png"):
        assert (out / f).stat().st_size > 0, f
    curve = pd.read_csv(out / "learning_curve.csv")
    assert curve["episode"].tolist() == [1, 2, 3, 4]
    client = MlflowClient(tracking_uri=f"sqlite:///{workdir / 'mlflow.db'}")
    run_id = summary["mlflow_run_id"]
    run = client.get_run(run_id)
    assert run.info.status == "FINISHED" and run.data.tags["hev.agent"] == "ddpg_expert"
    for key in ("train/total_reward", "train/fuel_g", "train/soc_final", "train/fuel_corrected_g",
                "train/gap_to_dp_pct", "train/wall_s"):
        hist = client.get_metric_history(run_id, key)
        assert sorted(m.step for m in hist) == [1, 2, 3, 4], key
    reward = {m.step: m.value for m in client.get_metric_history(run_id, "train/total_reward")}
    assert reward[3] == pytest.approx(curve["total_reward"].iloc[2])
    arts = {a.path for a in client.list_artifacts(run_id, "policy")}
    assert {"policy/actor.pt", "policy/policy.json"} <= arts

    # the policy by run id rolls out to the summary's greedy figures (evaluation only calls rollout)
    pt = build_powertrain(_compose(["experiment=smoke"]).vehicle)
    steps = prepare_steps(pt, Cycle.from_file(workdir / "short.csv"))
    for ref in (run_id, str(out)):
        policy = load_policy(ref)
        traj = rollout(pt, steps, policy.controller(steps, pt), 0.6, 0.6, 500.0)
        assert float(traj["fuel_g"].sum()) == pytest.approx(summary["fuel_g"], rel=1e-12)
    meta = json.loads((out / "policy/policy.json").read_text())
    assert meta["agent"] == "ddpg_expert" and meta["observation"]["features"]
    # without the output dir's policy the artifact store serves it
    (out / "policy").rename(out / "policy.bak")
    assert load_policy(run_id).engine_power_w(steps, 5, 0.6, pt) == policy.engine_power_w(steps, 5, 0.6, pt)

    # resume by run id, with a larger budget
    res = runner.invoke(app, ["train", "experiment=smoke", *short_cycle(workdir), "agent=ddpg_expert",
                              "train.episodes=6", f"resume={run_id}", f"hydra.run.dir={workdir}/more"])
    assert res.exit_code == 0, res.output
    more = json.loads((workdir / "more/summary.json").read_text())
    assert more["episodes"] == 6 and more["resumed_from"] == run_id
    assert client.get_run(more["mlflow_run_id"]).data.tags["upstream.resumed_from"] == run_id


def test_training_on_a_set_of_cycles(workdir, small):
    s = train(_compose(small + ["agent=dql", "train.cycles=[nycc,japan_10_15]", "train.episodes=2"]),
              workdir / "set")
    assert s["training_cycles"] == "nycc,japan_10_15"
    assert s["dp_fuel_g"] == pytest.approx(s["nycc.dp_fuel_g"] + s["japan_10_15.dp_fuel_g"])
    curve = pd.read_csv(workdir / "set/learning_curve.csv")
    assert curve["cycle"].tolist() == ["nycc", "japan_10_15"]


@pytest.mark.parametrize("override, needle", [
    ("agent.name=ppo", "agent.name"),
    ("agent=dql agent.name=ddpg", "agent.name"),
    ("agent=dql agent.bc_weight=5", "agent.bc_weight"),  # a DDPG-only key: not in the DQL schema
    ("agent=ddpg agent.expert_eps0=0.5", "agent.expert_eps0"),  # ddpg_expert-only
    ("agent.noise=pink", "agent.noise"),
    ("agent.critic_loss=l1", "agent.critic_loss"),
    ("agent=dql agent.critic_loss=huber", "agent.critic_loss"),  # DDPG agents only
    ("env.shaping=ecmz", "env.shaping"),
    ("agent.gamma=1.5", "agent.gamma"),
    ("train.episodes=0", "train.episodes"),
    ("env.features=[speed,gear]", "env.features"),
    ("train.cycles=[nosuchcycle]", "nosuchcycle"),
    ("expert=logged", "p_engine_w"),
])
def test_bad_input_is_one_line(workdir, override, needle):
    res = runner.invoke(app, ["train", "experiment=smoke", *short_cycle(workdir), "tracking.enabled=false",
                              *override.split(), f"hydra.run.dir={workdir}/bad"])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.startswith("hev train: error:")]
    assert len(lines) == 1 and needle in lines[0], res.output


@pytest.mark.parametrize("launcher", ["joblib", "basic"])
def test_two_job_multirun_gives_a_parent_and_two_finished_children(workdir, launcher):
    from mlflow.tracking import MlflowClient

    env = {**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{workdir / 'mlflow.db'}", "HEV_NO_PROGRESS": "1"}
    args = ["train", "-m", "agent=ddpg,dql", "experiment=smoke", *short_cycle(workdir), "train.plots=false",
            f"hydra/launcher={launcher}", f"hydra.sweep.dir={workdir}/sweep"]
    if launcher == "joblib":  # its jobs run in worker processes: the sweep is a process of its own too
        args.append("hydra.launcher.n_jobs=2")
        res = subprocess.run([*HEV_FAST, *args], cwd=workdir, env=env,
                             capture_output=True, text=True, timeout=600)
    else:  # basic runs the jobs in the sweep's own process: here (tests/inprocess.py)
        res = run_hev(*args, cwd=workdir, env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "2 of 2 jobs finished" in res.stdout, res.stdout[-2000:]
    client = MlflowClient(tracking_uri=env["MLFLOW_TRACKING_URI"])
    exp = client.get_experiment_by_name("hev-train")
    runs = client.search_runs([exp.experiment_id])
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    children = [r for r in runs if "mlflow.parentRunId" in r.data.tags]
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert len(children) == 2
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parents[0].info.run_id}
    assert sorted(r.data.tags["hev.agent"] for r in children) == ["ddpg", "dql"]
    assert all(r.info.status == "FINISHED" for r in children)
    for r in children:  # every episode's metrics made it into the store
        assert len(client.get_metric_history(r.info.run_id, "train/total_reward")) == 2
        assert (Path(r.data.tags["hev.output_dir"]) / "policy/actor.pt").exists()


def test_training_episodes_start_at_spread_socs_and_are_corrected_from_there(workdir, small):
    train(_compose(small + ["agent=dql", "train.episodes=4", "train.num_envs=4", "train.soc_initial_spread=0.1"]),
          workdir / "spread")
    curve = pd.read_csv(workdir / "spread/learning_curve.csv")
    s0 = curve["soc_initial"].to_numpy()
    assert len(set(s0)) == 4 and np.all(np.abs(s0 - 0.6) <= 0.1)
    # an episode that ends where it started needs no correction: corrected - fuel = F(s0) - F(sN)
    from hevems_cli.dp.soc_correction import corrected_fuel_equivalence

    row = curve.iloc[0]
    same = corrected_fuel_equivalence(row["fuel_g"], row["soc_final"], row["soc_initial"], 1.0)
    assert np.sign(row["fuel_corrected_g"] - row["fuel_g"]) == np.sign(same - row["fuel_g"])


def test_summary_cost_total_is_the_policys_eq10_cost_and_dp_cost_total_is_hev_dps(workdir, small):
    """cost_total: the deployed policy's seed Eq. 10 cost, i.e. the sum of its written trajectory's
    cost column; dp_cost_total: what `hev dp` reports as cost_total on the same cycle and grid."""
    s = train(_compose(small + ["agent=dql"]), workdir / "cost")
    traj = pd.read_parquet(workdir / "cost/trajectory_short.parquet")
    assert s["cost_total"] == pytest.approx(float(traj["cost"].sum()), rel=1e-12)
    assert s["cost_total"] >= s["fuel_g"]  # Eq. 10 adds a non-negative SoC term to the fuel
    res = runner.invoke(app, ["dp", *short_cycle(workdir), "dp.soc_step=0.002", "dp.pe_step_w=1000.0",
                              "dp.progress=false", "tracking.enabled=false", f"hydra.run.dir={workdir}/dp"])
    assert res.exit_code == 0, res.output
    dp = json.loads((workdir / "dp/summary.json").read_text())
    assert s["dp_cost_total"] == pytest.approx(dp["cost_total"], rel=1e-9)


def test_deploy_best_deploys_the_best_charge_sustaining_evaluation(workdir, small):
    """The same seed trained three times, deploying the last network, the best evaluated one by
    gap and by Eq. 10 cost: the same learning curve (the choice does not touch learning); `best`
    deploys the evaluation with the smallest gap among those ending within +-0.02 of SoC_0 (the
    last when there is none), `best_cost` the one with the smallest Eq. 10 cost, and each rollout
    gives that evaluation's figures; `last` gives the final evaluation's."""
    ov = small + ["agent=ddpg", "train.episodes=12", "train.num_envs=1", "train.eval_every=1"]
    best = train(_compose(ov + ["train.deploy=best"]), workdir / "best")
    last = train(_compose(ov + ["train.deploy=last"]), workdir / "last")
    cheapest = train(_compose(ov + ["train.deploy=best_cost"]), workdir / "cost")
    curve = pd.read_csv(workdir / "best" / "learning_curve.csv")
    for other in ("last", "cost"):
        pd.testing.assert_frame_equal(curve.drop(columns="wall_s"),
                                      pd.read_csv(workdir / other / "learning_curve.csv").drop(columns="wall_s"))
    soc0 = _compose(ov).problem.soc_initial
    sustaining = curve[(curve["eval_soc_final"] - soc0).abs() <= 0.02]
    assert last["deployed_episode"] == 12
    assert last["gap_to_dp_pct"] == pytest.approx(curve["eval_gap_to_dp_pct"].iloc[-1], rel=1e-9)
    if sustaining.empty:
        assert best["deployed_episode"] == cheapest["deployed_episode"] == 12
        assert best["best_sustaining_episode"] is None and cheapest["best_sustaining_cost_episode"] is None
        return
    pick = sustaining.loc[sustaining["eval_gap_to_dp_pct"].idxmin()]
    assert best["deployed_episode"] == best["best_sustaining_episode"] == int(pick["episode"])
    assert best["gap_to_dp_pct"] == pytest.approx(pick["eval_gap_to_dp_pct"], rel=1e-9)
    assert best["soc_final"] == pytest.approx(pick["eval_soc_final"], abs=1e-9)
    assert _same(_weights(workdir / "best"), _weights(workdir / "last")) == (best["deployed_episode"] == 12)
    # best_cost: the evaluation with the largest unshaped reward, i.e. the smallest Eq. 10 cost, whose
    # rollout's cost_total (summed from the written trajectory's model figures) is that evaluation's
    cheap = sustaining.loc[sustaining["eval_total_reward"].idxmax()]
    assert cheapest["deployed_episode"] == cheapest["best_sustaining_cost_episode"] == int(cheap["episode"])
    assert cheapest["cost_total"] == pytest.approx(-cheap["eval_total_reward"], rel=1e-9)
    assert cheapest["best_sustaining_cost_total"] == pytest.approx(-cheap["eval_total_reward"], rel=1e-9)
    assert cheapest["gap_to_dp_pct"] == pytest.approx(cheap["eval_gap_to_dp_pct"], rel=1e-9)


def test_greedy_evaluation_keeps_the_smallest_gap_and_the_smallest_cost_among_sustaining_ones(monkeypatch):
    """A scripted sequence of evaluations (gap %, Eq. 10 cost g, final SoC): the best by gap and the
    best by cost are different episodes, and an evaluation outside +-0.02 of SoC_0 with the
    smallest gap and cost of all is never kept (hand-picked answer: gap episode 3, cost episode 2)."""
    from types import SimpleNamespace

    from hevems_cli.agents import callbacks
    from hevems_cli.agents.loop import LoopState

    script = {1: (9.0, 900.0, 0.60), 2: (6.0, 410.0, 0.61), 3: (4.0, 700.0, 0.585), 4: (1.0, 300.0, 0.55),
              5: (5.0, 450.0, 0.60)}
    monkeypatch.setattr(callbacks, "greedy_eval", lambda agent, td, spec, cfg: [{"soc_final": script[state.episode][2]}])
    monkeypatch.setattr(callbacks, "totals", lambda rows: {"gap_to_dp_pct": script[state.episode][0],
                                                           "total_reward": -script[state.episode][1], "soc_in_range": True})
    net = torch.nn.Linear(1, 1)
    state = LoopState()
    s = SimpleNamespace(cfg=SimpleNamespace(train=SimpleNamespace(eval_every=1, episodes=5),
                                            problem=SimpleNamespace(soc_initial=0.6)),
                        state=state, agent=SimpleNamespace(export=lambda: (net, {})), td=None, spec=None)
    seen = {}
    for ep in range(1, 6):
        state.episode = ep
        state.curve.append({"episode": ep})
        with torch.no_grad():
            net.weight.fill_(float(ep))  # the weights say which episode they are from
        callbacks.GreedyEvaluation().on_round_end(s, ep - 1)
        seen[ep] = (state.best.get("episode"), state.best_cost.get("episode"))
    assert seen[5] == (3, 2)
    assert state.best["weights"]["weight"].item() == 3.0 and state.best_cost["weights"]["weight"].item() == 2.0
    assert state.best_cost["cost_total"] == 410.0 and state.best["gap_to_dp_pct"] == 4.0
