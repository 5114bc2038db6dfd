"""pipelines/ray_jobs.py without Ray: a job takes the launcher's folder and variables and gives the
worker's back; the launcher finds a job's folder as the job does; a job Ray lost is recorded FAILED,
its run among the sweep's RUNNING children found by its folder, and no other run touched.
(tests/integration/test_ray_cluster.py checks the same on a real cluster, where Ray is installed.)"""

from __future__ import annotations

import json
import os
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf, open_dict

from hevems_cli.configs import register_configs
from hevems_cli.paths import CONF_DIR
from hevems_cli.tracking import client
from hevems_cli.tracking.sweep import JOB_STATUS, PARENT_FILE, job_status
from hevems_pipelines import ray_jobs


def test_a_job_runs_in_the_launchers_folder_and_variables_and_gives_the_workers_back(tmp_path, monkeypatch):
    launcher, worker = tmp_path / "launcher", tmp_path / "worker"
    launcher.mkdir()
    worker.mkdir()
    monkeypatch.chdir(launcher)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:///launcher.db")
    monkeypatch.setenv("HEV_NO_PROGRESS", "1")
    monkeypatch.setenv("NOT_FORWARDED", "launcher")
    side = ray_jobs.launcher_side()
    assert side["cwd"] == str(launcher) and "NOT_FORWARDED" not in side["env"]
    # the worker: another folder, the raylet's environment
    monkeypatch.chdir(worker)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", "sqlite:///worker.db")
    monkeypatch.delenv("HEV_NO_PROGRESS")
    with ray_jobs.as_launcher(side):
        assert Path.cwd() == launcher
        assert os.environ["MLFLOW_TRACKING_URI"] == "sqlite:///launcher.db" and os.environ["HEV_NO_PROGRESS"] == "1"
    assert Path.cwd() == worker
    assert os.environ["MLFLOW_TRACKING_URI"] == "sqlite:///worker.db" and "HEV_NO_PROGRESS" not in os.environ


def test_a_launchers_folder_the_node_lacks_leaves_the_job_in_the_workers(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with ray_jobs.as_launcher({"cwd": str(tmp_path / "not-on-this-node"), "env": {}}):
        assert Path.cwd() == tmp_path


def _sweep_config(sweep_dir: Path, num: int):
    register_configs(("simulate",))
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("simulate", overrides=[f"hydra.sweep.dir={sweep_dir}"], return_hydra_config=True)
    with open_dict(cfg):
        cfg.hydra.job.num = num
    return cfg


def test_the_launcher_finds_a_jobs_folder_as_the_job_does(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = _sweep_config(Path("sweep"), 7)  # relative, as by default: under the launcher's folder
    before = HydraConfig.instance().cfg
    assert ray_jobs.job_dir(cfg) == tmp_path / "sweep" / "7"  # `${hydra:job.num}`, the job's own
    assert HydraConfig.instance().cfg is before
    assert not OmegaConf.is_readonly(cfg.hydra)  # the config submitted to Ray is left as it was


def test_a_lost_job_is_failed_with_its_run_and_no_other_run_is_touched(tmp_path, capsys):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    mc = client(uri)
    exp = mc.create_experiment("hev-train")
    sweep = tmp_path / "sweep"
    parent = mc.create_run(exp).info.run_id
    sweep.mkdir()
    (sweep / PARENT_FILE).write_text(parent)
    runs = {job: mc.create_run(exp, tags={"mlflow.parentRunId": parent, "hev.output_dir": str(sweep / job)}).info.run_id
            for job in ("0", "1")}
    other = mc.create_run(exp, tags={"hev.output_dir": str(sweep / "1")}).info.run_id  # not this sweep's
    tcfg = OmegaConf.create({"enabled": True, "uri": uri})
    ray_jobs.record_lost_job("train", tcfg, 1, sweep, sweep / "1", RuntimeError("The worker died unexpectedly\nmore"))
    assert capsys.readouterr().err == "hev train: job 1 failed: its Ray worker died (RuntimeError: The worker died unexpectedly)\n"
    assert job_status(sweep / "1") == "FAILED" and (sweep / "1" / ".hydra").is_dir()
    assert json.loads((sweep / "1" / JOB_STATUS).read_text())["error"].startswith("its Ray worker died")
    status = {name: mc.get_run(rid).info.status for name, rid in {**runs, "other": other, "parent": parent}.items()}
    assert status == {"0": "RUNNING", "1": "FAILED", "other": "RUNNING", "parent": "RUNNING"}
