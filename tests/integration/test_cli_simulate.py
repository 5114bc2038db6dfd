"""The CLI, the typed configs, tracking and `hev simulate` end to end."""

from __future__ import annotations

import json
import subprocess

import pytest
from typer.testing import CliRunner

from hevems_cli import tracking
from hevems_cli.cli import app
from tests.hev_zygote import HEV_FAST  # a forked `hev` (tests/hev_zygote.py)
from tests.inprocess import run_hev as _hev  # in this process: the `hev` process is not what these check

runner = CliRunner()


def _hev_process(*args, cwd=None, env=None):
    return subprocess.run([*HEV_FAST, *args], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=300)


def test_help_lists_the_stages():
    res = runner.invoke(app, ["--help"])
    assert res.exit_code == 0
    for stage in ("simulate", "ingest", "dp", "train", "eval", "cycles", "ui", "bench", "runs"):
        assert stage in res.output


@pytest.mark.parametrize(
    "override, needle",
    [
        ("vehicle.mass_kgg=1500", "mass_kgg"),  # unknown key
        ("vehicle.mass_kg=heavy", "vehicle.mass_kg"),  # wrong type
        ("cycle=nosuchcycle", "cycle/nosuchcycle"),  # unknown group option
        ("problem.delta=[1,2]", "problem.delta"),
    ],
)
def test_bad_config_fails_in_one_line_naming_the_key(workdir, override, needle):
    res = _hev("simulate", override, "tracking.enabled=false", cwd=workdir)
    assert res.returncode == 2
    err = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(err) == 1, res.stderr
    assert err[0].startswith("hev simulate: error:") and needle in err[0]


def test_cfg_job_prints_the_resolved_config(workdir):
    res = _hev("simulate", "cycle=hwfet", "--cfg", "job", cwd=workdir)
    assert res.returncode == 0
    assert "name: hwfet" in res.stdout and "mass_kg: 1325.0" in res.stdout


def test_simulate_udds_writes_summary_trajectory_and_an_mlflow_run(workdir):
    res = runner.invoke(app, ["simulate", "cycle=udds", "controller=rule", f"hydra.run.dir={workdir}/run"])
    assert res.exit_code == 0, res.output
    summary = json.loads((workdir / "run/summary.json").read_text())
    for key in ("fuel_g", "fuel_l_per_100km", "mpg", "soc_final", "distance_km", "wall_s", "mlflow_run_id"):
        assert key in summary
    assert (workdir / "run/trajectory.parquet").stat().st_size > 0
    assert summary["distance_km"] == pytest.approx(11.99, abs=0.01)
    # L/100 km and MPG follow from fuel and distance by hand
    litres = summary["fuel_g"] / 740.0
    assert summary["fuel_l_per_100km"] == pytest.approx(litres / summary["distance_km"] * 100)
    assert summary["mpg"] == pytest.approx(235.215 / summary["fuel_l_per_100km"])
    client = tracking.client(f"sqlite:///{workdir / 'mlflow.db'}")
    run = client.get_run(summary["mlflow_run_id"])
    assert run.info.status == "FINISHED"
    assert run.data.params["cycle.name"] == "udds"
    assert run.data.params["vehicle.mass_kg"] == "1325.0"
    assert run.data.metrics["fuel_g"] == pytest.approx(summary["fuel_g"])
    assert "input_sha256.cycle" in run.data.tags
    arts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"summary.json", ".hydra", "trajectory.parquet"} <= arts


def test_rule_baseline_on_udds_is_charge_sustaining_and_plausible(workdir):
    """Plausibility, not tuning: within +-0.02 SoC of the start and 2.5-6 L/100 km."""
    res = runner.invoke(app, ["simulate", "cycle=udds", "tracking.enabled=false", "plots=false",
                              f"hydra.run.dir={workdir}/r"])
    assert res.exit_code == 0, res.output
    s = json.loads((workdir / "r/summary.json").read_text())
    assert abs(s["soc_final"] - 0.6) <= 0.02
    assert 2.5 <= s["fuel_l_per_100km"] <= 6.0


def test_infeasible_cycle_exits_nonzero_with_one_line(workdir):
    res = _hev("simulate", "cycle=us06", "tracking.enabled=false", cwd=workdir)
    assert res.returncode == 2
    assert res.stderr.strip().count("\n") == 0 and "infeasible" in res.stderr
    ok = _hev("simulate", "cycle=us06", "problem.trace_miss=true", "tracking.enabled=false",
              "hydra.run.dir=tm", cwd=workdir)
    assert ok.returncode == 0, ok.stderr
    assert json.loads((workdir / "tm/summary.json").read_text())["trace_misses"] > 0


def test_failed_stage_marks_the_mlflow_run_failed(workdir):
    res = _hev("simulate", "cycle=us06", cwd=workdir)
    assert res.returncode == 2
    client = tracking.client(f"sqlite:///{workdir / 'mlflow.db'}")
    exp = client.get_experiment_by_name("hev-simulate")
    runs = client.search_runs([exp.experiment_id])
    assert [r.info.status for r in runs] == ["FAILED"]


def test_cycles_lists_the_shipped_cycles():
    res = runner.invoke(app, ["cycles"])
    assert res.exit_code == 0
    line = next(ln for ln in res.output.splitlines() if ln.startswith("udds"))
    assert "1370" in line and "11.990" in line
    show = runner.invoke(app, ["cycles", "show", "hwfet"])
    assert show.exit_code == 0 and "16.507" in show.output


def test_multirun_has_one_parent_and_a_child_per_job_and_survives_a_failing_job(workdir):
    res = _hev_process("simulate", "-m", "cycle=nycc,us06", "plots=false", f"hydra.sweep.dir={workdir}/sweep",
               cwd=workdir)
    # the sweep goes on past the failed job, then says so and exits non-zero
    assert res.returncode == 1, res.stderr
    assert "hev sweep: 1 of 2 jobs failed" in res.stderr
    client = tracking.client(f"sqlite:///{workdir / 'mlflow.db'}")
    exp = client.get_experiment_by_name("hev-simulate")
    runs = client.search_runs([exp.experiment_id])
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    children = [r for r in runs if "mlflow.parentRunId" in r.data.tags]
    assert len(parents) == 1 and len(children) == 2
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parents[0].info.run_id}
    by_cycle = {r.data.params["cycle.name"]: r.info.status for r in children}
    assert by_cycle == {"nycc": "FINISHED", "us06": "FAILED"}
    assert (workdir / "sweep/0/summary.json").exists() and not (workdir / "sweep/1/summary.json").exists()


@pytest.mark.new_store
def test_runs_lists_nothing_on_a_fresh_store(workdir):
    res = runner.invoke(app, ["runs"])
    assert res.exit_code == 0, res.output
    assert "no RUNNING runs" in res.output
