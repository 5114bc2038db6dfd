"""`hev server`: a real MLflow tracking server on 127.0.0.1, and stages run against it over HTTP.

The server runs in its own process on a free port and is stopped in a `finally` (the fixture)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hevems_cli import server
from hevems_cli.bench import short_cycle_csv
from hevems_cli.cli import app
from hevems_cli.tracking import client, wait_recorded
from tests.hev_zygote import HEV_FAST  # a forked `hev` (tests/hev_zygote.py)

# one xdist worker runs this file: its module fixture is built once (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("server")

runner = CliRunner()


@pytest.fixture(scope="module")
def tracking_server(tmp_path_factory):
    """A server on SQLite in a temporary folder; yields (url, folder)."""
    where = tmp_path_factory.mktemp("server")
    proc, url = server.start(server.free_port(), f"sqlite:///{where / 'server.db'}", where / "artifacts",
                             log_file=where / "server.log")
    try:
        yield url, where
    finally:
        server.stop(proc)
    assert proc.poll() is not None


def _hev(args: list[str], cwd: Path, url: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, MLFLOW_TRACKING_URI=url)  # nothing else changed, so the zygote forks it
    return subprocess.run([*HEV_FAST, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)


def test_server_refuses_unusable_arguments_in_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    for args, needle in (
        (["--port", "70000"], "--port 70000"),
        (["--backend-store-uri", "mlruns/"], "--backend-store-uri mlruns/"),
        (["--artifacts-destination", str(blocker / "sub")], "--artifacts-destination"),
    ):
        res = runner.invoke(app, ["server", *args])
        assert res.exit_code == 2, res.output
        lines = [ln for ln in res.output.splitlines() if ln.startswith("hev server: error:")]
        assert len(lines) == 1 and needle in lines[0], res.output


def test_server_listens_on_loopback_only():
    cmd = server.server_command(5000, "sqlite:///x.db", Path("a"))
    assert cmd[cmd.index("--host") + 1] == "127.0.0.1"


@pytest.mark.slow
def test_dp_and_a_two_job_train_sweep_against_the_server(tracking_server, tmp_path):
    url, where = tracking_server
    cyc = short_cycle_csv(tmp_path)
    cycle = ["cycle=file", f"cycle.path={cyc}", "cycle.name=short"]
    dp = _hev(["dp", *cycle, "dp.progress=false", f"hydra.run.dir={tmp_path}/dp"], tmp_path, url)
    assert dp.returncode == 0, dp.stderr
    assert "View run" not in dp.stdout  # MLflow's own line on a server run's end is kept off stdout
    sweep = _hev(["train", "-m", "experiment=smoke", *cycle, "train.plots=false", "train.episodes=2", "train.log_every=1",
                  "seed=0,1", f"hydra.sweep.dir={tmp_path}/sweep"], tmp_path, url)
    assert sweep.returncode == 0, sweep.stderr
    assert not (tmp_path / "mlflow.db").exists()  # nothing went to a local store
    mc = client(url)

    # `hev dp` tracks in the background (tracking.mode): its recorder logs the run over HTTP
    wait_recorded(tmp_path / "dp", timeout_s=120)
    dp_summary = json.loads((tmp_path / "dp/summary.json").read_text())
    run = mc.get_run(dp_summary["mlflow_run_id"])
    assert run.info.status == "FINISHED"
    assert run.data.params["cycle.path"] == str(cyc)
    assert run.data.metrics["fuel_g"] == pytest.approx(dp_summary["fuel_g"])
    assert run.info.artifact_uri.startswith("mlflow-artifacts:")  # proxied by the server
    assert {"summary.json", ".hydra"} <= {a.path for a in mc.list_artifacts(run.info.run_id)}
    # the artifact is what the stage wrote, served back over HTTP
    got = mc.download_artifacts(run.info.run_id, "summary.json", str(tmp_path))
    assert json.loads(Path(got).read_text()) == dp_summary

    exp = mc.get_experiment_by_name("hev-train")
    runs = mc.search_runs([exp.experiment_id])
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    children = [r for r in runs if "mlflow.parentRunId" in r.data.tags]
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert len(children) == 2
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parents[0].info.run_id}
    assert sorted(r.data.params["seed"] for r in children) == ["0", "1"]
    for r in children:
        assert r.info.status == "FINISHED"
        assert [m.step for m in mc.get_metric_history(r.info.run_id, "train/fuel_g")] == [1, 2]
        assert {"policy/actor.pt", "policy/policy.json"} <= {a.path for a in mc.list_artifacts(r.info.run_id, "policy")}
    # the artifacts live where the server was told to keep them
    assert any((where / "artifacts").rglob("actor.pt"))


def _postgres_uri(tmp_path: Path) -> tuple[str, list[str]] | None:
    """A throw-away PostgreSQL cluster (initdb + pg_ctl) when this machine can start one:
    (uri, stop command), else None. PostgreSQL refuses to run as root."""
    if os.environ.get("HEV_TEST_POSTGRES_URI"):
        return os.environ["HEV_TEST_POSTGRES_URI"], []
    if not (shutil.which("initdb") and shutil.which("pg_ctl")) or os.geteuid() == 0:
        return None
    pytest.importorskip("psycopg2")
    data, port = tmp_path / "pg", server.free_port()
    subprocess.run(["initdb", "-D", str(data), "-U", "hev", "--auth=trust"], check=True, capture_output=True)
    subprocess.run(["pg_ctl", "-D", str(data), "-w", "-o", f"-p {port} -k {tmp_path} -h 127.0.0.1", "start"],
                   check=True, capture_output=True)
    subprocess.run(["createdb", "-h", "127.0.0.1", "-p", str(port), "-U", "hev", "mlflow"], check=True)
    return f"postgresql://hev@127.0.0.1:{port}/mlflow", ["pg_ctl", "-D", str(data), "-m", "fast", "stop"]


@pytest.mark.slow
def test_server_on_postgresql(tmp_path):
    """PostgreSQL backend store (HEV_TEST_POSTGRES_URI, or a local cluster when not root)."""
    found = _postgres_uri(tmp_path)
    if found is None:
        pytest.skip("no PostgreSQL can be started here (needs initdb/pg_ctl, not root, psycopg2) "
                    "and HEV_TEST_POSTGRES_URI is not set")
    pytest.importorskip("psycopg2")
    uri, stop_pg = found
    try:
        proc, url = server.start(server.free_port(), uri, tmp_path / "artifacts", log_file=tmp_path / "server.log")
        try:
            res = _hev(["simulate", "cycle=nycc", f"hydra.run.dir={tmp_path}/sim"], tmp_path, url)
            assert res.returncode == 0, res.stderr
            summary = json.loads((tmp_path / "sim/summary.json").read_text())
            run = client(url).get_run(summary["mlflow_run_id"])
            assert run.info.status == "FINISHED" and run.data.params["cycle.name"] == "nycc"
        finally:
            server.stop(proc)
    finally:
        if stop_pg:
            subprocess.run(stop_pg, capture_output=True)
