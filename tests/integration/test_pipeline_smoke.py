"""CI smoke test: the demo's pipeline (ingest -> dp -> train x3 -> eval, each a `hev` process, forked
from the worker's zygote: tests/hev_zygote.py; `make reproduce-quick` runs fresh ones) on
short cycles with a tiny budget, then `hev export` and `hev report` (in this process); checks that
every artefact exists, parses and hangs together. Not a quality check: two training episodes learn
nothing."""

from __future__ import annotations

import json
import os

import pandas as pd
import pytest

from hevems_cli import tracking
from hevems_cli.paths import CONF_DIR, DATA_DIR
from hevems_pipelines.demo import AGENTS, DemoPlan, run_demo
from tests.hev_zygote import HEV_FAST
from tests.inprocess import run_hev

COARSE = ["soc_step=0.002", "pe_step_w=1000"]


def _tiny_train() -> list[str]:
    if (CONF_DIR / "experiment" / "smoke.yaml").exists():
        return ["experiment=smoke"]
    return ["train.episodes=2"]


@pytest.mark.slow
def test_whole_pipeline_on_short_cycles(workdir):
    logs = DATA_DIR / "realworld" / "cmap" / "4113492_1"  # one vehicle, one day (cycle1's)
    if not logs.is_dir():
        pytest.skip("CMAP logs not shipped")
    env = {**os.environ, "HEV_NO_PROGRESS": "1"}
    plan = DemoPlan(
        train_cycle="nycc", eval_cycle="japan_10_15",
        ingest=["source=cmap", f"input={logs}", f"output={workdir / 'catalog'}"],
        dp=[f"dp.{o}" for o in COARSE],
        train=[*_tiny_train(), *[f"dp.{o}" for o in COARSE]],
        eval=[*[f"eval.dp.{o}" for o in COARSE], "eval.curve_min_points=5", "sdp.soc_step=0.01", "sdp.pe_step_w=2000"],
        out_root=workdir / "demo", env=env, hev=HEV_FAST,
    )
    lines: list[str] = []
    res = run_demo(plan, log=lines.append)
    out = "\n".join(lines)
    print(out)
    assert "$ hev ingest" in out and "$ hev eval japan_10_15" in out and "report:" in out
    assert "causal baselines: ecms " in out and " | sdp " in out  # make demo: sdp beside ecms

    # ingest wrote a catalog that parses
    cat = pd.read_parquet(workdir / "catalog" / "catalog.parquet")
    assert len(cat) >= 1 and "trip_id" in cat.columns
    # eval summary: every method, every figure, the trajectories
    s = res["summary"]
    assert s["cycle"] == "japan_10_15" and {"dp", "rule", "ecms", "sdp", *AGENTS} <= set(s["methods"])
    for name, m in s["methods"].items():
        assert m["fuel_g"] >= 0 and 0.2 <= m["soc_final"] <= 0.9  # an untrained agent may never start
        assert m["fuel_corrected_g"] > 0 and m["pct_of_dp"] > 0
        df = pd.read_parquet(res["eval_dir"] / "trajectories" / f"{name}.parquet")
        assert len(df) == s["steps"] and df["fuel_g"].sum() == pytest.approx(m["fuel_g"])
    for agent in AGENTS:
        m = s["methods"][agent]
        assert m["episodes"] >= 1 and m["train_wall_s"] > 0 and m["decision_us"] > 0
        assert m["train_run_id"] == res["train_runs"][agent]
    for f in s["figures"]:
        p = res["eval_dir"] / f
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000
    assert {"soc.png", "rewards.png", "operating_points.png"} <= set(s["figures"])
    report = res["report"].read_text()
    assert "| ddpg_expert |" in report and "(soc.png)" in report
    # the eval run is linked to the three train runs
    client = tracking.client()
    run = client.get_run(s["mlflow_run_id"])
    for agent in AGENTS:
        assert run.data.tags[f"upstream.train.{agent}"] == res["train_runs"][agent]

    # real-time export of a trained actor, by run id, as a user types it (in this process,
    # tests/inprocess.py: the demo's stages above are the subprocesses under test)
    rid = res["train_runs"]["ddpg_expert"]
    ex = run_hev("export", rid, "--out", str(workdir / "exp"), cwd=workdir, env=env)
    assert ex.returncode == 0, ex.stderr
    manifest = json.loads((workdir / "exp" / "export.json").read_text())
    # the default agents choose the equivalence action (env.action=equivalence): that is the graph's output
    assert manifest["output"]["name"] == "equivalence_action" and "torchscript" in manifest["files"]
    # `hev report run_id=...` rebuilds the same report from the store
    rep = run_hev("report", f"run_id={s['mlflow_run_id']}", f"out={workdir / 'rep'}", cwd=workdir, env=env)
    assert rep.returncode == 0, rep.stderr
    assert (workdir / "rep" / "report.md").read_text() == report
