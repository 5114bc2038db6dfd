"""The stage runner under failure (issue 12): sweeps with failed jobs, typos under -m, signals,
orphaned runs, an unusable tracking store or output folder, physically impossible settings."""

from __future__ import annotations

import json
import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from hevems_cli import tracking
from hevems_cli.configs import compose_typed
from hevems_cli.errors import HevError, StageInterrupted
from hevems_pipelines import runs as runs_stage
from hevems_pipelines.runner import interruptible, sweep_variants
from tests.hev_zygote import PYTHON_C_FAST  # `python -c`, forked (tests/hev_zygote.py)
from tests.inprocess import run_hev

# unusable, read-only, new stores, and stages that meet a store that does not exist yet
# (tests/conftest.py `workdir`: new_store leaves the store to the stages)
pytestmark = pytest.mark.new_store
NO_TRACKING = "tracking.enabled=false"


def _hev(*args, cwd, env=None, timeout=300):
    """In this process (tests/inprocess.py): these check the stage runner's answers, not the process;
    signals and a dying store keep their own processes below. `timeout` is a subprocess's only."""
    return run_hev(*args, cwd=cwd, env=env)


def _one_error_line(res, stage: str) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith(f"hev {stage}: error:"), lines[0]
    return lines[0]


# --- multirun ----------------------------------------------------------------------------------

@pytest.mark.parametrize("override, needle", [
    ("vehicle.mass_kgg=1000,1500", "mass_kgg"),  # unknown key
    ("cycle=udds,nosuchcycle", "cycle/nosuchcycle"),  # unknown option in the second sweep value
    ("vehicle.mass_kg=1000,heavy", "vehicle.mass_kg"),  # wrong type
])
def test_a_typo_under_multirun_is_one_line_and_exit_2(workdir, override, needle):
    res = _hev("simulate", "-m", override, NO_TRACKING, f"hydra.sweep.dir={workdir}/sweep", cwd=workdir)
    assert res.returncode == 2
    assert needle in _one_error_line(res, "simulate")
    assert not (workdir / "sweep").exists()  # nothing ran


def test_sweep_variants_compose_each_value_once_not_the_product():
    variants = sweep_variants(["a=1,2,3", "b=x", "c=p,q"])
    # the first value of every sweep, then each further value with the others at their first
    assert variants == [["a=1", "b=x", "c=p"], ["a=2", "b=x", "c=p"], ["a=3", "b=x", "c=p"],
                        ["a=1", "b=x", "c=q"]]
    # range() expands; glob() and interval() are the sweeper's, left out of the check
    assert sweep_variants(["cycle=glob(u*)", "m=range(1,3)", "d=interval(0,1)"]) == [["m=1"], ["m=2"]]


def test_a_sweep_with_every_job_ok_exits_0_and_counts_them(workdir):
    res = _hev("simulate", "-m", "cycle=nycc,hwfet", "plots=false", NO_TRACKING,
               f"hydra.sweep.dir={workdir}/sweep", cwd=workdir)
    assert res.returncode == 0, res.stderr
    assert "hev sweep: 2 of 2 jobs finished" in res.stdout


# --- signals -----------------------------------------------------------------------------------

def test_sigterm_inside_the_block_raises_stage_interrupted_and_the_handler_is_restored():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(StageInterrupted) as exc, interruptible():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler runs before this returns
    assert exc.value.signum == signal.SIGTERM and exc.value.exit_code == 128 + signal.SIGTERM
    assert "SIGTERM" in str(exc.value)
    assert signal.getsignal(signal.SIGTERM) is before


def test_stage_interrupted_is_not_swallowed_by_except_exception():
    assert not issubclass(StageInterrupted, Exception)


SELF_KILLING_STAGE = """
import os, signal, sys, time
import hevems_pipelines.simulate as stage

def run(cfg, out_dir, run):
    os.kill(os.getpid(), signal.{sig})
    time.sleep(60)
    raise AssertionError("not interrupted")

stage.run = run  # the runner imports hevems_pipelines.simulate by name: it gets this one
from hevems_cli.cli import app
sys.argv = ["hev", "simulate", "plots=false", "hydra.run.dir=run"]
app()
"""


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_marks_the_run_killed_and_exits_128_plus_signum(workdir, sig):
    res = subprocess.run([*PYTHON_C_FAST, SELF_KILLING_STAGE.format(sig=sig)], capture_output=True,
                         text=True, cwd=workdir, timeout=300)
    signum = getattr(signal, sig)
    assert res.returncode == 128 + signum, res.stderr
    assert f"interrupted by {sig}" in res.stderr and "Traceback" not in res.stderr
    mc = tracking.client()
    runs = mc.search_runs([mc.get_experiment_by_name("hev-simulate").experiment_id])
    assert [r.info.status for r in runs] == ["KILLED"]
    tags = runs[0].data.tags
    assert tags["hev.host"] == socket.gethostname() and int(tags["hev.pid"]) > 0


# --- orphaned runs -----------------------------------------------------------------------------

def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def _run_with(mc, exp_id, tags: dict) -> str:
    return mc.create_run(exp_id, tags=tags).info.run_id


def test_runs_repair_marks_only_runs_whose_process_is_gone(workdir, capsys):
    mc = tracking.client()
    exp = tracking.experiment_id(mc, "hev-test")
    host = socket.gethostname()
    dead = _run_with(mc, exp, {"hev.host": host, "hev.pid": str(_dead_pid())})
    alive = _run_with(mc, exp, tracking.process_tags())
    elsewhere = _run_with(mc, exp, {"hev.host": host + "-other", "hev.pid": "1"})
    untagged = _run_with(mc, exp, {})
    assert runs_stage.main(repair=False) == 0
    listing = capsys.readouterr().out
    assert "1 run(s) whose process is gone" in listing
    assert mc.get_run(dead).info.status == "RUNNING"  # listing alone changes nothing
    assert runs_stage.main(repair=True) == 0
    status = {rid: mc.get_run(rid).info.status for rid in (dead, alive, elsewhere, untagged)}
    assert status == {dead: "KILLED", alive: "RUNNING", elsewhere: "RUNNING", untagged: "RUNNING"}


def test_a_reused_pid_counts_as_gone():
    tags = tracking.process_tags()
    assert tracking.process_state(tags) == "alive"
    if not tags["hev.pid_start"]:
        pytest.skip("no /proc on this system")
    assert tracking.process_state({**tags, "hev.pid_start": "1"}) == "gone"


def test_liveness_reads_a_child_with_parentheses_in_its_name_and_counts_a_zombie_dead(tmp_path):
    """/proc/PID/stat puts the command name in parentheses; a name holding ') ' must not shift the
    fields. A killed child not yet reaped is a zombie: not running, its run's process 'gone'."""
    from hevems_cli.tracking import liveness

    if not Path("/proc/self/stat").exists():
        pytest.skip("no /proc on this system")
    odd = tmp_path / "sl) e (ep"
    odd.write_bytes(Path("/bin/sleep").read_bytes())
    odd.chmod(0o755)
    child = subprocess.Popen([str(odd), "30"])
    try:
        comm, deadline = Path(f"/proc/{child.pid}/comm"), time.monotonic() + 10
        while comm.read_text().strip() != odd.name and time.monotonic() < deadline:  # until the exec
            time.sleep(0.01)
        assert comm.read_text().strip() == odd.name
        assert child.pid in liveness.child_pids() and liveness.running(child.pid)
        tags = {"hev.host": socket.gethostname(), "hev.pid": str(child.pid),
                "hev.pid_start": liveness.start_ticks(child.pid)}
        assert tracking.process_state(tags) == "alive"
        assert liveness.wait_exited([child.pid], timeout_s=0.3, poll_s=0.05) == [child.pid]
        os.kill(child.pid, signal.SIGKILL)
        assert liveness.wait_exited([child.pid], timeout_s=10, poll_s=0.05) == []  # a zombie now, not reaped
        assert liveness.zombie(child.pid) and not liveness.running(child.pid)
        assert tracking.process_state(tags) == "gone"
    finally:
        child.kill()
        child.wait()
    assert not liveness.running(child.pid) and child.pid not in liveness.child_pids()


# --- tracking store ----------------------------------------------------------------------------

def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("args", [["hydra.run.dir=run"], ["-m", "cycle=udds,hwfet", "hydra.sweep.dir=sweep"]])
def test_an_unreachable_tracking_server_fails_in_seconds_in_one_line(workdir, args):
    env = {**os.environ, "MLFLOW_TRACKING_URI": f"http://127.0.0.1:{_closed_port()}"}
    t0 = time.monotonic()
    res = _hev("simulate", "plots=false", *args, cwd=workdir, env=env, timeout=120)
    assert res.returncode == 2
    line = _one_error_line(res, "simulate")
    assert "unreachable" in line and "tracking.enabled=false" in line
    assert time.monotonic() - t0 < 60  # MLflow's own retries took 4 minutes


@pytest.mark.parametrize("damage", ["corrupt", "locked"])
def test_an_unusable_sqlite_store_fails_in_one_line(workdir, damage):
    db = workdir / "mlflow.db"
    if damage == "corrupt":
        db.write_bytes(b"this is not a database" * 100)
        holder = None
    else:
        holder = sqlite3.connect(db)
        holder.execute("CREATE TABLE t (x)")
        holder.commit()
        holder.execute("BEGIN EXCLUSIVE")
    try:
        res = _hev("simulate", "plots=false", "hydra.run.dir=run", cwd=workdir)
    finally:
        if holder is not None:
            holder.close()
    assert res.returncode == 2
    line = _one_error_line(res, "simulate")
    assert str(db) in line and "tracking.enabled=false" in line
    assert ("locked" in line) if damage == "locked" else ("not a database" in line)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes read-only files anyway")
def test_a_read_only_sqlite_store_fails_in_one_line(workdir):
    db = workdir / "mlflow.db"
    sqlite3.connect(db).close()
    db.chmod(0o444)
    res = _hev("simulate", "plots=false", "hydra.run.dir=run", cwd=workdir)
    assert res.returncode == 2 and "not writable" in _one_error_line(res, "simulate")


def test_check_store_accepts_a_fresh_and_an_existing_store(workdir):
    tracking.check_store()  # no file yet: the folder is writable
    tracking.client().search_experiments()  # MLflow creates the database
    tracking.check_store()


# --- output folders ----------------------------------------------------------------------------

@pytest.mark.parametrize("args, needle", [
    (["hydra.run.dir=afile"], "hydra.run.dir=afile: is a file"),
    (["hydra.run.dir=afile/sub"], "is under the file"),
    (["hydra.run.dir=/sys/hev_outputs"], "cannot write in /sys"),  # read-only even for root
    (["-m", "cycle=udds,hwfet", "hydra.sweep.dir=afile"], "hydra.sweep.dir=afile: is a file"),
])
def test_an_unusable_output_folder_is_one_line(workdir, args, needle):
    (workdir / "afile").write_text("x")
    res = _hev("simulate", NO_TRACKING, *args, cwd=workdir)
    assert res.returncode == 2
    assert needle in _one_error_line(res, "simulate")


def test_an_output_option_naming_a_file_is_one_line(workdir):
    (workdir / "afile").write_text("x")
    res = _hev("ingest", "output=afile", NO_TRACKING, cwd=workdir)
    assert res.returncode == 2
    assert "output=afile: is a file" in _one_error_line(res, "ingest")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in read-only folders anyway")
def test_a_read_only_output_folder_is_one_line(workdir):
    ro = workdir / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    res = _hev("simulate", NO_TRACKING, f"hydra.run.dir={ro}/run", cwd=workdir)
    assert res.returncode == 2 and "cannot write in" in _one_error_line(res, "simulate")


# --- physical settings -------------------------------------------------------------------------

@pytest.mark.parametrize("overrides, needle", [
    (["vehicle.mass_kg=-1325"], "vehicle.mass_kg=-1325.0: must be > 0"),
    (["vehicle.mass_kg=0"], "vehicle.mass_kg=0.0: must be > 0"),
    (["vehicle.battery_capacity_ah=0"], "vehicle.battery_capacity_ah=0.0"),
    (["vehicle.battery_r0_ohm=-0.1"], "vehicle.battery_r0_ohm"),
    (["vehicle.drag_coeff=nan"], "vehicle.drag_coeff"),
    (["vehicle.engine_speed_min_rpm=5000"], "vehicle.engine_speed_min_rpm=5000.0: must be below"),
    (["vehicle.soc_min=0.9", "vehicle.soc_max=0.2"], "vehicle.soc_min=0.9: must be below"),
    (["vehicle.soc_max=1.2"], "vehicle.soc_max=1.2: must be in [0, 1]"),
    (["problem.soc_initial=1.5"], "problem.soc_initial=1.5: must be in [0, 1]"),
    (["problem.soc_initial=0.1"], "problem.soc_initial=0.1: must lie in the SoC window"),
    (["problem.soc_ref=0.9"], "problem.soc_ref=0.9: must lie strictly inside"),
    (["problem.delta=-1"], "problem.delta=-1.0"),
    (["controller.soc_low=2"], "controller.soc_low"),
])
def test_impossible_settings_are_rejected_naming_key_and_value(overrides, needle):
    with pytest.raises(HevError) as exc:
        compose_typed("simulate", overrides)
    assert needle in str(exc.value) and "\n" not in str(exc.value)


def test_the_shipped_defaults_of_every_stage_pass_the_checks():
    for stage in ("simulate", "dp", "eval", "train", "ingest"):
        compose_typed(stage)


@pytest.mark.parametrize("stage", ["simulate", "dp"])
def test_an_impossible_setting_is_one_line_exit_2_and_no_fuel_figure(workdir, stage):
    res = _hev(stage, "vehicle.mass_kg=-1", NO_TRACKING, "hydra.run.dir=run", cwd=workdir)
    assert res.returncode == 2
    assert "vehicle.mass_kg=-1.0" in _one_error_line(res, stage)
    assert "mpg" not in res.stdout and not (workdir / "run" / "summary.json").exists()


def test_a_controller_leaving_steps_infeasible_fails_without_a_fuel_figure(workdir):
    # a 0.0002-wide SoC window: the rule cannot keep SoC inside it at most steps
    res = _hev("simulate", "vehicle.soc_min=0.5999", "vehicle.soc_max=0.6001", "plots=false", NO_TRACKING,
               "hydra.run.dir=run", cwd=workdir)
    assert res.returncode == 2
    line = _one_error_line(res, "simulate")
    assert "steps infeasible" in line and "mpg" not in res.stdout
    assert not (workdir / "run" / "summary.json").exists()
    traj = Path(workdir / "run" / "trajectory.parquet")
    assert traj.exists()  # kept for inspection
    n_bad = int(line.split(" left ")[1].split(" of ")[0])
    assert n_bad == int((~pd.read_parquet(traj)["feasible"]).sum()) > 0


def test_a_sweep_summary_is_json_for_each_finished_job(workdir):
    res = _hev("dp", "-m", "cycle=nycc,us06", "dp.plots=false", NO_TRACKING, f"hydra.sweep.dir={workdir}/s",
               cwd=workdir)
    assert res.returncode == 1 and "hev sweep: 1 of 2 jobs failed" in res.stderr
    status = {d.name: json.loads((d / "job_status.json").read_text())["status"] for d in (workdir / "s").iterdir()
              if d.is_dir()}
    assert status == {"0": "FINISHED", "1": "FAILED"}


STORE_DIES_MID_RUN = """
import sys
import hevems_pipelines.simulate as stage

def run(cfg, out_dir, run):
    (out_dir / "partial.txt").write_text("kept")

    def dead(*args, **kwargs):
        raise ConnectionError("server went away")

    run.client.log_batch = dead
    run.set_tags({"a": "1"})
    raise AssertionError("the store error was swallowed")

stage.run = run
from hevems_cli.cli import app
sys.argv = ["hev", "simulate", "plots=false", "hydra.run.dir=run"]
app()
"""


def test_a_store_failing_mid_run_is_one_line_and_keeps_the_outputs(workdir):
    res = subprocess.run([*PYTHON_C_FAST, STORE_DIES_MID_RUN], capture_output=True, text=True,
                         cwd=workdir, timeout=300)
    assert res.returncode == 2
    line = _one_error_line(res, "simulate")
    assert "server went away" in line and "local outputs are kept in" in line
    assert (workdir / "run" / "partial.txt").read_text() == "kept"


@pytest.mark.parametrize("stage, override, choices", [
    ("dp", "dp.terminal=sometimes", "[hard, soft, free]"),
    ("dp", "dp.kernel=cuda", "[numba, numpy]"),
    ("simulate", "vehicle.battery_model=lookup", "[constant, table]"),
    ("simulate", "controller.name=mpc", "[rule, ecms, sdp]"),
])
def test_a_choice_outside_its_enum_is_one_line_naming_key_and_choices(workdir, stage, override, choices):
    res = _hev(stage, override, NO_TRACKING, cwd=workdir)
    assert res.returncode == 2
    line = _one_error_line(res, stage)
    assert override.split("=")[0] in line and choices in line


def test_a_signal_during_a_sweep_kills_the_job_and_the_parent_run(workdir):
    script = SELF_KILLING_STAGE.format(sig="SIGTERM").replace(
        '"plots=false", "hydra.run.dir=run"', '"-m", "cycle=udds,hwfet", "plots=false", "hydra.sweep.dir=sweep"')
    res = subprocess.run([*PYTHON_C_FAST, script], capture_output=True, text=True, cwd=workdir, timeout=300)
    assert res.returncode == 128 + signal.SIGTERM, res.stderr
    mc = tracking.client()
    runs = mc.search_runs([mc.get_experiment_by_name("hev-simulate").experiment_id])
    # the parent and the first job; the sweep stopped there
    assert sorted(r.info.status for r in runs) == ["KILLED", "KILLED"]
    assert not (workdir / "sweep" / "1").exists()
