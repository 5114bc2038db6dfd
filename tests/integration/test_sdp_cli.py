"""`hev sdp` end to end: the artefact with its trips, the policy, the trajectory, DP beside it, the cache."""

from __future__ import annotations

import json
import os

import numpy as np
import pandas as pd

from hevems_cli.model.api import TRAJECTORY_COLUMNS
from hevems_cli.sdp import driver_model as dm
from tests.inprocess import run_hev

TRIPS = ["cmap_4112082_1_20070703T072005", "cmap_4112082_1_20070703T134035", "cmap_4112082_1_20070703T163548"]
ARGS = [f"driver.trips=[{','.join(TRIPS)}]", "sdp.soc_step=0.01", "sdp.pe_step_w=2000", "sdp.tol_g=0.5",
        "cycle=catalog", "cycle.trip_id=cmap_4116361_1_20070313T135528",
        "tracking.enabled=false"]


def _hev(tmp_path, out, *args, stage="sdp"):
    """In this process (tests/inprocess.py): the stage's outputs are checked, not its process."""
    return run_hev(stage, *ARGS, f"hydra.run.dir={out}", *args, cwd=tmp_path, env=dict(os.environ, HEV_NO_PROGRESS="1"))


def test_cli_outputs_and_cache(tmp_path):
    out = tmp_path / "a"
    r = _hev(tmp_path, out)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["trips"] == 3 and s["converged"] and not s["cache_hit"]
    assert s["dp_cost_total"] <= s["sdp_cost_total"]
    assert dm.load(out).trips == TRIPS
    traj = pd.read_parquet(out / "trajectory.parquet")
    assert list(traj.columns) == TRAJECTORY_COLUMNS and traj["feasible"].all()
    pol = np.load(out / "policy.npz")
    assert pol["J"].shape == (s["states"], s["soc_points"]) and np.isfinite(pol["J"]).all()
    assert (out / "transitions.png").stat().st_size > 0
    r2 = _hev(tmp_path, tmp_path / "b")
    assert r2.returncode == 0, r2.stderr
    s2 = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert s2["cache_hit"] and s2["sdp_cost_total"] == s["sdp_cost_total"]

    # controller=sdp in hev simulate: the same cached solution, the same trajectory
    r3 = _hev(tmp_path, tmp_path / "sim", "controller=sdp", "plots=false", stage="simulate")
    assert r3.returncode == 0, r3.stderr
    s3 = json.loads((tmp_path / "sim" / "summary.json").read_text())
    assert s3["controller"] == "sdp" and s3["sdp_cache_hit"]
    assert s3["fuel_g"] == s["sdp_fuel_g"] and s3["soc_final"] == s["sdp_soc_final"]
