"""`hev dp` end to end (outputs, MLflow, sweep, errors), the pipeline's error paths, the cache."""

from __future__ import annotations

import json
import os
import subprocess
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from hevems_cli import tracking
from hevems_cli.configs.common import CycleConfig, ProblemConfig, VehicleConfig
from hevems_cli.configs.dp import DPConfig, DPGridConfig
from hevems_cli.cycles import Cycle
from hevems_cli.dp import cache_key, solve_cached
from hevems_cli.errors import InfeasibleCycleError
from hevems_cli.model.api import TRAJECTORY_COLUMNS, prepare_steps
from hevems_cli.model.build import build_powertrain
from hevems_cli.tracking import StageRun
from hevems_pipelines import dp as pipeline
from tests.hev_zygote import HEV_FAST  # a forked `hev` (tests/hev_zygote.py)
from tests.inprocess import run_hev

SUMMARY_KEYS = {"fuel_g", "fuel_l_per_100km", "mpg", "soc_final", "cost_total", "soc_points", "action_points",
                "steps", "kernel_s", "wall_s", "trace_misses", "mlflow_run_id"}
COARSE = ["dp.soc_step=0.005", "dp.pe_step_w=2000", "dp.progress=false"]


def _hev(tmp_path, *args, timeout=120):
    """`hev dp ARGS` through the console script, in its own process."""
    env = dict(os.environ, MLFLOW_TRACKING_URI=f"sqlite:///{tmp_path}/mlflow.db")
    return subprocess.run([*HEV_FAST, "dp", *args], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=timeout)


def _hev_here(tmp_path, *args):
    """The same command in this process (tests/inprocess.py), where the process is not what is checked."""
    return run_hev("dp", *args, cwd=tmp_path, env=dict(os.environ, MLFLOW_TRACKING_URI=f"sqlite:///{tmp_path}/mlflow.db"))


def test_cli_udds_outputs_and_mlflow(tmp_path):
    out = tmp_path / "out"
    # sync: the run is in MLflow when the command returns (background: tests/integration/test_startup.py)
    r = _hev(tmp_path, "cycle=udds", f"hydra.run.dir={out}", "dp.progress=false", "dp.tradeoff=true",
             "dp.tradeoff_offsets=[-0.02,0.0,0.02]", "dp.terminal=hard", "tracking.mode=sync")
    assert r.returncode == 0, r.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= summary.keys()
    assert (summary["steps"], summary["soc_points"], summary["action_points"]) == (1369, 701, 115)
    assert 2.3 <= summary["fuel_l_per_100km"] <= 3.5
    assert summary["tradeoff_slope_g_per_soc"] > 0
    traj = pd.read_parquet(out / "trajectory.parquet")
    assert list(traj.columns) == TRAJECTORY_COLUMNS
    assert traj["fuel_g"].sum() == pytest.approx(summary["fuel_g"])
    for name in ("soc.png", "power_split.png", "tradeoff.png", "tradeoff.csv"):
        assert (out / name).stat().st_size > 0
    assert len(pd.read_csv(out / "tradeoff.csv")) == 3
    assert list((tmp_path / ".hev_cache" / "dp").iterdir())  # the expert trajectory is cached

    client = tracking.client(f"sqlite:///{tmp_path}/mlflow.db")
    run = client.get_run(summary["mlflow_run_id"])
    assert run.info.status == "FINISHED"
    assert run.data.metrics["fuel_g"] == pytest.approx(summary["fuel_g"])
    assert run.data.params["dp.soc_step"] == "0.001"
    arts = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"trajectory.parquet", "summary.json", "tradeoff.csv", "plots"} <= arts


def test_cli_sweep(tmp_path):
    # MLflow parent/child runs are the stage framework's; here the sweep itself, without tracking
    r = _hev_here(tmp_path, "-m", "cycle=udds,hwfet", f"hydra.sweep.dir={tmp_path}/sweep", "tracking.enabled=false",
             *COARSE)
    assert r.returncode == 0, r.stderr
    summaries = [json.loads((tmp_path / "sweep" / str(i) / "summary.json").read_text()) for i in (0, 1)]
    assert {s["cycle"] for s in summaries} == {"udds", "hwfet"}
    assert all(s["soc_points"] == 141 and s["action_points"] == 30 for s in summaries)


def test_pipeline_uses_the_cache(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = DPConfig(cycle=CycleConfig(name="hwfet"),
                   dp=DPGridConfig(progress=False, plots=False, soc_step=0.005, pe_step_w=2000.0))
    first = pipeline.run(cfg, tmp_path / "a", StageRun())
    second = pipeline.run(cfg, tmp_path / "b", StageRun())
    assert (first["cache_hit"], second["cache_hit"]) == (False, True)
    assert second["fuel_g"] == first["fuel_g"]
    assert (tmp_path / ".hev_cache" / "dp").is_dir()
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "a" / "trajectory.parquet"),
                                  pd.read_parquet(tmp_path / "b" / "trajectory.parquet"))


def test_cli_infeasible_cycle_is_one_line(tmp_path):
    r = _hev_here(tmp_path, "cycle=us06", f"hydra.run.dir={tmp_path}/out", "tracking.enabled=false", *COARSE)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("hev dp:")]
    assert len(lines) == 1 and "infeasible" in lines[0] and "trace_miss" in lines[0]
    assert "Traceback" not in r.stderr


def test_cli_config_typo_names_the_key(tmp_path):
    r = _hev_here(tmp_path, "dp.soc_stepp=0.01")
    assert r.returncode == 2
    assert "soc_stepp" in r.stderr and "Traceback" not in r.stderr


def test_an_unknown_group_option_lists_every_option_on_one_line(tmp_path):
    from hevems_cli.paths import CONF_DIR

    r = _hev_here(tmp_path, "cycle=nope")
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr
    shipped = sorted(p.stem for p in (CONF_DIR / "cycle").glob("*.yaml"))
    assert shipped and all(name in lines[0] for name in shipped)  # none cut off (the last ones were)


def _cfg(tmp_path, **dp):
    """us06 on a coarse SoC grid, no plots, no cache."""
    return DPConfig(cycle=CycleConfig(name="us06"),
                    dp=DPGridConfig(progress=False, plots=False, cache=False, soc_step=0.002, **dp))


def test_pipeline_infeasible_and_trace_miss(tmp_path):
    cfg = _cfg(tmp_path)
    with pytest.raises(InfeasibleCycleError, match="us06") as exc:
        pipeline.run(cfg, tmp_path / "a", StageRun())
    bad_times = {t for t, *_ in exc.value.rows}
    cfg.problem.trace_miss = True
    summary = pipeline.run(cfg, tmp_path / "b", StageRun())
    assert summary["trace_misses"] == len(bad_times) > 0
    assert summary["infeasible_steps"] == 0
    traj = pd.read_parquet(tmp_path / "b" / "trajectory.parquet")
    requested = prepare_steps(build_powertrain(cfg.vehicle), Cycle.standard("us06"), True).p_demand_requested_w
    clipped = traj["p_demand_w"].to_numpy() < requested - 1e-9
    # DP followed the clipped demand exactly at the steps the model reported, and only there
    assert set(traj["time_s"][clipped]) == bad_times


def test_solve_cached_round_trip(tmp_path):
    vehicle, cycle, problem = VehicleConfig(), Cycle.standard("hwfet"), ProblemConfig()
    dp = DPGridConfig(progress=False, soc_step=0.005, pe_step_w=2000.0)
    first = solve_cached(vehicle, cycle, problem, dp, tmp_path)
    second = solve_cached(vehicle, cycle, problem, dp, tmp_path)
    assert not first.cache_hit and second.cache_hit
    np.testing.assert_array_equal(first.pe_w, second.pe_w)
    np.testing.assert_array_equal(first.soc, second.soc)
    pd.testing.assert_frame_equal(first.trajectory, second.trajectory)
    assert second.figures == first.figures and second.kernel_s == first.kernel_s
    key = cache_key(vehicle, cycle, problem, dp)
    assert key == first.cache_key
    # every part of the problem is in the key
    assert cache_key(vehicle, cycle, replace(problem, delta=400.0), dp) != key
    assert cache_key(vehicle, cycle, problem, replace(dp, soc_step=0.0025)) != key
    assert cache_key(vehicle, cycle, problem, replace(dp, terminal="free")) != key
    assert cache_key(replace(vehicle, mass_kg=1400.0), cycle, problem, dp) != key
    assert cache_key(vehicle, Cycle.standard("udds"), problem, dp) != key
    assert cache_key(vehicle, cycle, problem, replace(dp, kernel="numpy")) == key  # same result either way
    # a damaged entry is recomputed, not trusted
    (tmp_path / key / "arrays.npz").write_bytes(b"not an npz")
    third = solve_cached(vehicle, cycle, problem, dp, tmp_path)
    assert not third.cache_hit
    np.testing.assert_array_equal(third.pe_w, first.pe_w)
