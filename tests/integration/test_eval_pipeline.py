"""`hev eval` against the real DP and model on a short cycle (coarse DP grid to keep it fast):
DP replayed as a policy reproduces DP, the DP-curve correction of DP's own trajectories, and the
stage end to end (summary, trajectories, figures, report, MLflow run, bad input)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from hevems_cli.agents.data import CycleRef
from hevems_cli.cli import app
from hevems_cli.configs.common import ProblemConfig, VehicleConfig
from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.configs.simulate import RuleControllerConfig
from hevems_cli.controllers.rule import rule_policy
from hevems_cli.cycles import Cycle
from hevems_cli.dp import fuel_vs_final_soc, solve
from hevems_cli.dp.soc_correction import DPReference, FuelSocCurve, fuel_soc_table, gap_to_dp_pct
from hevems_cli.evaluation.scoring import add_pct_of_dp, score
from hevems_cli.model.api import evaluate_actions, prepare_steps, rollout, trajectory_figures
from hevems_cli.model.build import build_powertrain

# one xdist worker runs this file: its module fixture is built once (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("eval_pipeline")

runner = CliRunner()
GRID = DPGridConfig(soc_step=0.002, pe_step_w=1000.0, progress=False, cache=False)
GRID_ARGS = ["eval.dp.soc_step=0.002", "eval.dp.pe_step_w=1000", "eval.dp.progress=false", "eval.curve_min_points=5",
             "sdp.soc_step=0.01", "sdp.pe_step_w=2000", "sdp.tol_g=0.5", "sdp.progress=false"]  # the sdp method's grids


def short_cycle(n: int = 240) -> Cycle:
    c = Cycle.standard("nycc")
    return Cycle(f"nycc{n}", c.time_s[:n], c.speed_mps[:n])


@pytest.fixture(scope="module")
def dp_case():
    pt = build_powertrain(VehicleConfig())
    steps = prepare_steps(pt, short_cycle())
    p = ProblemConfig()
    return pt, steps, p, solve(pt, steps, p, GRID)


def test_dp_replayed_as_a_policy_reproduces_dp(dp_case):
    pt, steps, p, dp = dp_case
    closed = rollout(pt, steps, lambda k, soc: float(dp.pe_w[k]), p.soc_initial, p.soc_ref, p.delta)
    opened = evaluate_actions(pt, steps, dp.pe_w, p.soc_initial, p.soc_ref, p.delta)
    for df in (closed, opened):
        f = trajectory_figures(df, steps.distance_m, 0.74)
        assert f["fuel_g"] == pytest.approx(dp.figures["fuel_g"], rel=1e-12)
        assert f["soc_final"] == pytest.approx(dp.figures["soc_final"], abs=1e-12)
        assert f["cost_total"] == pytest.approx(float(dp.trajectory["cost"].sum()), rel=1e-12)
        assert np.allclose(df["p_engine_w"], dp.trajectory["p_engine_w"])


@pytest.fixture(scope="module")
def curve_case(dp_case):
    pt, steps, p, dp = dp_case
    table = fuel_vs_final_soc(pt, steps, p, GRID, [0.58, 0.59, 0.6, 0.61, 0.62], tol=0.001, progress=False)
    return table, FuelSocCurve.from_table(table)


def test_dp_curve_correction_of_dp_itself(dp_case, curve_case):
    pt, steps, p, dp = dp_case
    ok, curve = curve_case
    ref = DPReference.from_dp("nycc", dp, p.soc_initial, 456.0, curve)
    # each pinned DP trajectory is a point of the curve: corrected exactly to F(SoC_0), no extra charge
    f0 = curve.fuel_at(p.soc_initial)
    for s, f in zip(ok["soc_final"], ok["fuel_g"], strict=True):
        assert ref.corrected_dp(f, s) == pytest.approx(f0, abs=1e-9)
    # the trajectory pinned at SoC_0 (it ends within +-0.001 of it) is corrected only by its small
    # SoC difference, at most at the curve's steepest slope
    row = ok.loc[(ok["soc_target"] - 0.6).abs().idxmin()]
    steepest = float(np.max(np.diff(curve.fuel_g) / np.diff(curve.soc_final)))
    assert abs(row["soc_final"] - 0.6) <= 0.001 + 1e-9
    assert abs(ref.corrected_dp(row["fuel_g"], row["soc_final"]) - row["fuel_g"]) <= abs(row["soc_final"] - 0.6) * steepest
    # the curve rises with the final SoC (ending fuller costs fuel), and DP's own charge-sustaining
    # solution sits on it up to the grid's interpolation
    assert np.all(np.diff(ok["fuel_g"].to_numpy()) > 0)
    assert abs(curve.fuel_at(dp.figures["soc_final"]) - dp.figures["fuel_g"]) < 0.01 * dp.figures["fuel_g"]


def test_dp_reference_of_a_pinned_solution_is_its_own_fuel(dp_case, curve_case):
    """The corrected fuel of DP's own end point is DP's fuel: the reference of the solution pinned
    at SoC_0 is the curve's F(SoC_0), and that solution's gap to itself is zero."""
    pt, steps, p, _ = dp_case
    _, curve = curve_case
    pinned = solve(pt, steps, p, replace(GRID, terminal="hard", terminal_tol=0.001))
    ref = DPReference.from_dp("nycc", pinned, p.soc_initial, 456.0, curve)
    assert ref.dp_raw_fuel_g == pinned.figures["fuel_g"] and ref.dp_soc_final == pinned.figures["soc_final"]
    assert ref.corrected(ref.dp_raw_fuel_g, ref.dp_soc_final) == ref.dp_fuel_g
    assert ref.gap_pct(pinned.figures["fuel_g"], pinned.figures["soc_final"]) == 0.0
    assert ref.dp_fuel_g == pytest.approx(curve.fuel_at(p.soc_initial), abs=1e-9)


def test_slope_is_a_finite_difference_of_independently_solved_dp_points(dp_case, curve_case):
    pt, steps, p, _ = dp_case
    _, curve = curve_case
    lo, hi = (fuel_vs_final_soc(pt, steps, p, GRID, [x], tol=0.001, progress=False).iloc[0] for x in (0.59, 0.61))
    assert curve.slope_at(0.6) == pytest.approx((hi.fuel_g - lo.fuel_g) / (hi.soc_final - lo.soc_final), rel=1e-9)
    ref = DPReference("nycc", float("nan"), 0.6, 0.6, 456.0, curve)
    assert ref.g_per_soc_dp() == curve.slope_at(0.6) > 0


def test_train_gap_and_eval_pct_of_dp_agree_on_one_trajectory(dp_case, curve_case):
    """Training's gap to DP (the trainer's CycleRef) and evaluation's % of DP (scoring) on the same
    rule-controller trajectory: pct = 100 / (1 + gap / 100), for both correction methods."""
    pt, steps, p, dp = dp_case
    _, curve = curve_case
    rule = rollout(pt, steps, rule_policy(RuleControllerConfig(), steps, pt.pe_max_w), p.soc_initial, p.soc_ref,
                   p.delta)
    fig = trajectory_figures(rule, steps.distance_m, 0.74)
    ref = CycleRef.from_dp("nycc", dp, p.soc_initial, 456.0, curve)
    methods = {"dp": score(dp.trajectory, steps.distance_m, 0.74, ref, kind="dp"),
               "rule": score(rule, steps.distance_m, 0.74, ref, kind="rule")}
    add_pct_of_dp(methods)
    gap = ref.gap_pct(fig["fuel_g"], fig["soc_final"])
    assert abs(gap) > 0.1  # a real gap, not the trivial case
    assert methods["rule"]["pct_of_dp"] == pytest.approx(100.0 / (1.0 + gap / 100.0), rel=1e-12)
    # the equivalence method: a trainer without a curve against the eval's constant-factor column
    eq = CycleRef.from_dp("nycc", dp, p.soc_initial, 456.0)
    gap_eq = eq.gap_pct(fig["fuel_g"], fig["soc_final"])
    assert methods["rule"]["pct_of_dp_equiv"] == pytest.approx(100.0 / (1.0 + gap_eq / 100.0), rel=1e-12)
    assert gap_to_dp_pct(methods["rule"]["fuel_corrected_g"], methods["dp"]["fuel_corrected_g"]) == gap


def test_curve_cache_returns_what_was_solved(dp_case, tmp_path):
    V = VehicleConfig
    pt, steps, p, _ = dp_case
    grid = replace(GRID, cache=True, cache_dir=str(tmp_path))
    cycle = short_cycle()
    first = fuel_soc_table(pt, steps, V(), cycle, p, grid, [0.59, 0.6])
    (entry,) = tmp_path.glob("fuel_vs_final_soc-*.json")
    again = fuel_soc_table(pt, steps, V(), cycle, p, grid, [0.59, 0.6])
    pd.testing.assert_frame_equal(first, again, check_dtype=False)
    entry.write_text("{ damaged")  # a damaged entry is solved again (the same, bar the timing)
    solved = fuel_soc_table(pt, steps, V(), cycle, p, grid, [0.59, 0.6])
    pd.testing.assert_frame_equal(first.drop(columns="kernel_s"), solved.drop(columns="kernel_s"))


@pytest.fixture
def short_csv(workdir):
    c = short_cycle()
    path = workdir / "short.csv"
    pd.DataFrame({"time_s": c.time_s, "speed_mps": c.speed_mps}).to_csv(path, index=False)
    return path


def _policy_dir(root):
    """A policy folder in the train stage's own format (real Actor, seeded random weights)."""
    import torch

    from hevems_cli.agents.networks import Actor
    from hevems_cli.agents.policy import save_policy
    from hevems_cli.configs.train import EnvConfig
    from hevems_cli.env.core import obs_spec

    torch.manual_seed(3)
    spec = obs_spec(EnvConfig(), 0.6)
    actor = Actor(spec.dim, [16, 16], 0.0, 57000.0)

    class Agent:
        def policy_network(self):
            return actor

        def policy_meta(self):
            return {"kind": "actor", "action_low_w": 0.0, "action_high_w": 57000.0}

    save_policy(root / "policy", Agent(), "ddpg", [16, 16], spec, {})
    (root / "summary.json").write_text(json.dumps({"agent": "ddpg", "episodes": 7, "train_wall_s": 90.0,
                                                   "training_cycles": "udds"}))
    pd.DataFrame({"episode": [1, 2, 3], "cycle": "udds", "total_reward": [-900.0, -700.0, -650.0]}).to_csv(
        root / "learning_curve.csv", index=False)
    return root


def test_eval_stage_end_to_end(workdir, short_csv):
    from mlflow.tracking import MlflowClient

    pol = _policy_dir(workdir / "train_run")
    out = workdir / "ev"
    res = runner.invoke(app, ["eval", "file", f"cycle.path={short_csv}", f"eval.runs=[{pol}]", *GRID_ARGS,
                              f"hydra.run.dir={out}"])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert s["cycle"] == "file" and set(s["methods"]) == {"dp", "rule", "ecms", "sdp", "ddpg"}
    for m in s["methods"].values():
        for key in ("fuel_g", "fuel_l_per_100km", "mpg", "soc_final", "fuel_corrected_g", "fuel_corrected_equiv_g",
                    "pct_of_dp", "train_wall_s", "decision_us", "episodes", "cost_total"):
            assert key in m
        assert m["mpg"] == pytest.approx(235.215 / m["fuel_l_per_100km"])
    dp, rule, ecms, ddpg = (s["methods"][k] for k in ("dp", "rule", "ecms", "ddpg"))
    assert dp["pct_of_dp"] == pytest.approx(100.0)
    # DP is optimal for the SoC-corrected fuel: nothing beats it by more than the interpolation
    # (not for ECMS: DP's curve prices the SoC_ref penalty, ECMS's fuel-only argmin may run below
    # SoC_ref and save fuel DP would not; tests/unit/test_ecms.py holds the invariants that are true)
    assert rule["pct_of_dp"] <= 100.5 and ddpg["pct_of_dp"] <= 100.5
    assert ddpg["episodes"] == 7 and ddpg["train_wall_s"] == 90.0 and ddpg["train_cycle"] == "udds"
    assert ddpg["decision_us"] > 0 and rule["decision_us"] > 0 and ecms["decision_us"] > 0 and dp["decision_us"] is None
    # trajectories: one per method, readable, consistent with the summary
    for name, m in s["methods"].items():
        df = pd.read_parquet(out / "trajectories" / f"{name}.parquet")
        assert df["fuel_g"].sum() == pytest.approx(m["fuel_g"])
    # figures and the report beside them
    for f in s["figures"]:
        assert (out / f).stat().st_size > 5000
    assert {"soc.png", "power_split_ddpg.png", "rewards.png", "operating_points.png"} <= set(s["figures"])
    md = (out / "report.md").read_text()
    assert "| ddpg |" in md and "(operating_points.png)" in md
    # one MLflow run with per-method metrics, linked to nothing it did not read
    client = MlflowClient()
    run = client.get_run(s["mlflow_run_id"])
    assert run.info.status == "FINISHED"
    assert run.data.metrics["dp.fuel_g"] == pytest.approx(dp["fuel_g"])
    assert run.data.metrics["ddpg.pct_of_dp"] == pytest.approx(ddpg["pct_of_dp"])
    arts = {a.path for a in client.list_artifacts(run.info.run_id, "report")}
    assert "report/report.md" in arts and "report/soc.png" in arts

    # `hev report eval_dir=...` rebuilds the same report from the stored summary
    (out / "report.md").unlink()
    res = runner.invoke(app, ["report", f"eval_dir={out}"])
    assert res.exit_code == 0, res.output
    assert (out / "report.md").read_text() == md
    # ... and from the run id alone, into a folder of its own
    res = runner.invoke(app, ["report", f"run_id={s['mlflow_run_id']}", f"out={workdir / 'rep'}"])
    assert res.exit_code == 0, res.output
    assert (workdir / "rep" / "report.md").read_text() == md
    assert (workdir / "rep" / "soc.png").exists()
    # ... and with no argument, the latest finished eval run
    (out / "report.md").unlink()
    assert runner.invoke(app, ["report"]).exit_code == 0 and (out / "report.md").read_text() == md
    bad = runner.invoke(app, ["report", "eval_dir=/no/such/dir"])
    assert bad.exit_code == 2 and "hev report: error: eval_dir" in bad.output


def test_eval_tracked_in_the_background_finds_the_stores_train_runs(workdir, short_csv):
    """`tracking.mode=background`: the stage logs into a JournalRun, which has no MLflow client of
    its own; eval still reads the store's train runs (it used to take the run's client, None, and
    evaluate the baselines only), and the recorder links the policy's train run upstream."""
    from hevems_cli import tracking

    pol = _policy_dir(workdir / "train_run")
    mc = tracking.client()
    train = mc.create_run(tracking.experiment_id(mc, "hev-train"),
                          tags={"hev.stage": "train", "hev.agent": "ddpg", "hev.output_dir": str(pol)})
    mc.set_terminated(train.info.run_id, "FINISHED")
    out = workdir / "ev"
    res = runner.invoke(app, ["eval", "file", f"cycle.path={short_csv}", *GRID_ARGS, "eval.plots=false",
                              "tracking.mode=background", f"hydra.run.dir={out}"])
    assert res.exit_code == 0, res.output
    assert "no trained policy found" not in res.output
    s = json.loads((out / "summary.json").read_text())
    assert set(s["methods"]) == {"dp", "rule", "ecms", "sdp", "ddpg"}
    assert s["methods"]["ddpg"]["train_run_id"] == train.info.run_id
    assert s["methods"]["ddpg"]["policy"] == str(pol / "policy")
    recorded = mc.get_run(tracking.wait_recorded(out, timeout_s=120))
    assert recorded.data.tags["hev.tracking_mode"] == "background"
    assert recorded.data.tags["upstream.train.ddpg"] == train.info.run_id


def test_eval_bad_input_is_one_line(workdir, short_csv):
    from tests.inprocess import run_hev  # in this process: the stage's answer is checked, not the process

    cmd = ["eval", "file", f"cycle.path={short_csv}", *GRID_ARGS, "tracking.enabled=false"]
    res = run_hev(*cmd, "eval.runs=[nonexistent-thing]", cwd=workdir)
    assert res.returncode == 2
    err = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("hev eval: error: eval.runs:"), res.stderr
    res = run_hev(*cmd, "eval.correction_eta=high", cwd=workdir)
    assert res.returncode == 2 and "eval.correction_eta" in res.stderr
