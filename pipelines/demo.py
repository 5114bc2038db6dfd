"""`hev demo` (what `make demo` runs): the whole pipeline, exactly as a user types it.

    hev ingest                                         shipped logs -> data/catalog
    hev dp cycle=cycle1                                DP optimum on the training cycle
    hev train agent=A cycle=cycle1 experiment=demo     A = ddpg_expert, ddpg, dql (short budget)
    hev eval cycle2 eval.runs=[...]                    DP, rule, ecms, sdp and the three agents on the unseen cycle

then prints the comparison table, the two classical causal controllers side by side (adaptive ECMS
and the SDP of the driver model) and where report.md is. Each stage is a subprocess of `hev`
(the commands are printed); outputs go under `outputs/demo/<time>/` in the working directory, runs
into the working directory's MLflow store. `hev demo --help` for the options
(a shorter budget, other cycles); `tests/integration/test_pipeline_smoke.py` runs the same code on a short cycle.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from hevems_cli.evaluation.report import text_table
from hevems_cli.paths import CONF_DIR

AGENTS = ("ddpg_expert", "ddpg", "dql")


@dataclass
class DemoPlan:
    train_cycle: str = "cycle1"
    eval_cycle: str = "cycle2"
    agents: tuple[str, ...] = AGENTS
    ingest: list[str] = field(default_factory=list)  # overrides of `hev ingest`; None: skip the stage
    dp: list[str] = field(default_factory=list)  # overrides shared by `hev dp`
    train: list[str] = field(default_factory=list)  # overrides of each `hev train`
    eval: list[str] = field(default_factory=list)  # overrides of `hev eval`
    skip_ingest: bool = False
    out_root: Path | None = None
    env: dict | None = None  # environment of the subprocesses (None: inherit)
    hev: list[str] | None = None  # the command that starts a stage's process (None: this environment's `hev`)


def _hev() -> list[str]:
    """The `hev` console script of this interpreter's environment (else the module)."""
    exe = Path(sys.executable).with_name("hev")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "hevems_cli.cli"]


def default_train_budget() -> list[str]:
    """The train stage's `experiment=demo` when it ships one, else a short explicit budget."""
    if (CONF_DIR / "experiment" / "demo.yaml").exists():
        return ["experiment=demo"]
    return ["train.episodes=20"]


class StageFailed(RuntimeError):
    pass


def _noise(line: str) -> bool:
    """Progress bars and MLflow's store set-up chatter: not worth repeating in the demo's log."""
    return "\r" in line or "%|" in line or "INFO mlflow" in line


def run_stage(args: list[str], env: dict | None, log, hev: list[str] | None = None) -> float:
    cmd = ["hev", *args]
    log(f"$ {shlex.join(cmd)}")
    t0 = time.perf_counter()
    res = subprocess.run([*(hev or _hev()), *args], env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    dt = time.perf_counter() - t0
    tail = [ln for ln in res.stdout.splitlines() if ln.strip() and not _noise(ln)][-6:]
    for ln in tail:
        log(f"    {ln}")
    if res.returncode != 0:
        raise StageFailed(f"`{shlex.join(cmd)}` failed (exit {res.returncode}):\n{res.stdout[-3000:]}")
    log(f"    ({dt:.1f} s)")
    return dt


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def causal_line(summary: dict) -> str:
    """'causal baselines: ecms ... | sdp ...': % of DP and Eq. 10 cost over DP's of each present."""
    methods = summary.get("methods", {})
    dp_cost = methods.get("dp", {}).get("cost_total")
    parts = []
    for name in ("ecms", "sdp"):
        m = methods.get(name)
        if not m or m.get("pct_of_dp") is None:
            continue
        cost = f", cost {m['cost_total'] / dp_cost:.3f}x DP's" if dp_cost and m.get("cost_total") is not None else ""
        parts.append(f"{name} {m['pct_of_dp']:.1f} % of DP{cost}")
    return "causal baselines: " + " | ".join(parts) if parts else ""


def run_demo(plan: DemoPlan, log=print) -> dict:
    """Run the pipeline; returns {'eval_dir', 'summary', 'report', 'timings', 'train_runs'}."""
    t_all = time.perf_counter()
    root = plan.out_root or Path("outputs") / "demo" / time.strftime("%Y-%m-%d_%H-%M-%S")
    root.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    if not plan.skip_ingest:
        timings["ingest"] = run_stage(["ingest", *plan.ingest, f"hydra.run.dir={root / 'ingest'}"], plan.env, log,
                                      plan.hev)
    timings["dp"] = run_stage(["dp", f"cycle={plan.train_cycle}", *plan.dp, f"hydra.run.dir={root / 'dp'}"],
                              plan.env, log, plan.hev)
    train_runs: dict[str, str] = {}
    for agent in plan.agents:
        d = root / f"train_{agent}"
        timings[f"train {agent}"] = run_stage(
            ["train", f"agent={agent}", f"cycle={plan.train_cycle}", *plan.train, f"hydra.run.dir={d}"], plan.env, log,
            plan.hev)
        rid = _summary(d).get("mlflow_run_id")
        train_runs[agent] = rid or str(d)
    runs = ",".join(train_runs.values())
    ev = root / "eval"
    timings["eval"] = run_stage(["eval", plan.eval_cycle, f"eval.runs=[{runs}]", *plan.eval, f"hydra.run.dir={ev}"],
                                plan.env, log, plan.hev)
    summary = _summary(ev)
    timings["total"] = time.perf_counter() - t_all
    log("")
    log(f"Comparison on {summary['cycle']} (agents trained on {plan.train_cycle}; seed Table 3):")
    log(text_table(summary))
    causal = causal_line(summary)
    if causal:
        log(causal)
    log("")
    log("stage times: " + ", ".join(f"{k} {v:.0f} s" for k, v in timings.items()))
    log(f"figures: {', '.join(summary.get('figures', []))}")
    log(f"report: {ev / 'report.md'}")
    return {"eval_dir": ev, "summary": summary, "report": ev / "report.md", "timings": timings,
            "train_runs": train_runs}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="hev demo", description=__doc__.split("\n\n")[0])
    ap.add_argument("--train-cycle", default="cycle1")
    ap.add_argument("--eval-cycle", default="cycle2")
    ap.add_argument("--agents", default=",".join(AGENTS), help="comma-separated (default: %(default)s)")
    ap.add_argument("--train", default=None,
                    help="overrides of each `hev train`, space-separated (default: experiment=demo)")
    ap.add_argument("--overrides", default="",
                    help="overrides of every stage after ingest (dp, train, eval), space-separated, "
                         "e.g. vehicle=prius_measured")
    ap.add_argument("--skip-ingest", action="store_true", help="reuse the existing data/catalog")
    ap.add_argument("--out", default=None, help="output root (default outputs/demo/<time>)")
    a = ap.parse_args(argv)
    shared = shlex.split(a.overrides)
    plan = DemoPlan(train_cycle=a.train_cycle, eval_cycle=a.eval_cycle, agents=tuple(a.agents.split(",")),
                    dp=shared, eval=list(shared),
                    train=[*(shlex.split(a.train) if a.train is not None else default_train_budget()), *shared],
                    skip_ingest=a.skip_ingest, out_root=Path(a.out) if a.out else None,
                    env={**os.environ, "HEV_NO_PROGRESS": os.environ.get("HEV_NO_PROGRESS", "1")})
    try:
        run_demo(plan)
    except StageFailed as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
