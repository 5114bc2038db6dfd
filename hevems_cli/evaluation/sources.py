"""Which trained policies to evaluate, and what their train runs say about them.

A source is named by an MLflow run id of a train run, or by a path: a train run's output folder,
its `policy/` folder, or a file in that folder (`actor.pt`, `policy.json`). With no source named,
every agent's latest FINISHED train run in the store's train experiment is used.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from hevems_cli.agents import load_policy
from hevems_cli.errors import HevError
from hevems_cli.evaluation.baselines import BASELINES
from hevems_cli.metrics import finite_or_none
from hevems_cli.tracking import resolve_run

# learning-curve metric of a train run (total reward per episode, step = episode), most likely first
REWARD_KEYS = ("train/total_reward", "total_reward", "episode_reward", "reward_total")
LEARNING_CURVE_FILES = ("learning_curve.csv", "learning_curve.parquet")
# from the train run's summary: episodes (and wall time) until the greedy actor came within 5 % / 3 %
# of DP on its training cycle (None: never)
CONVERGENCE_KEYS = ("episodes_to_5pct", "episodes_to_3pct", "wall_s_to_5pct", "wall_s_to_3pct", "gap_to_dp_pct")


@dataclass
class PolicySource:
    name: str  # method name in the tables and figures
    agent: str
    ref: str  # what `hevems_cli.agents.load_policy` is given (run id or policy folder)
    run_id: str | None = None
    train_dir: Path | None = None
    train_cycle: str | None = None
    train_wall_s: float | None = None
    episodes: int | None = None
    reward_curve: tuple[np.ndarray, np.ndarray] | None = None  # (episode, total reward)
    info: dict = field(default_factory=dict)


def _agent_of_run(run) -> str | None:
    tags, params = run.data.tags, run.data.params
    for key in ("hev.agent", "agent"):
        if tags.get(key):
            return tags[key]
    for key in ("agent.name", "agent"):
        if params.get(key):
            return params[key]
    return None


def _policy_dir(path: Path) -> Path | None:
    """The policy folder a user path points at (train output dir, policy dir, or a file in it)."""
    folder = path.parent if path.is_file() else path
    if (folder / "policy.json").exists():  # a policy folder under any name
        return folder
    try:
        return resolve_run(path, "policy")
    except HevError:
        return None


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def _learning_curve_file(train_dir: Path | None) -> tuple[np.ndarray, np.ndarray] | None:
    if train_dir is None:
        return None
    for name in LEARNING_CURVE_FILES:
        f = train_dir / name
        if not f.exists():
            continue
        df = pd.read_csv(f) if f.suffix == ".csv" else pd.read_parquet(f)
        rcol = next((c for c in df.columns if c in REWARD_KEYS or "reward" in c), None)
        if rcol is None:
            continue
        ep = df["episode"].to_numpy(float) if "episode" in df.columns else np.arange(1, len(df) + 1, dtype=float)
        if "cycle" in df.columns and df["cycle"].nunique() > 1:  # several training cycles: sum per episode
            g = df.groupby("episode")[rcol].sum()
            return g.index.to_numpy(float), g.to_numpy(float)
        return ep, df[rcol].to_numpy(float)
    return None


def _reward_history(client, run) -> tuple[np.ndarray, np.ndarray] | None:
    keys = [k for k in REWARD_KEYS if k in run.data.metrics]
    keys += sorted(k for k in run.data.metrics if k.startswith("train/") and "reward" in k and k not in keys)
    for key in keys:
        hist = client.get_metric_history(run.info.run_id, key)
        if len(hist) >= 1:
            hist = sorted(hist, key=lambda m: (m.step, m.timestamp))
            return np.array([m.step for m in hist], float), np.array([m.value for m in hist], float)
    return None


def _from_summary(src: PolicySource, summary: dict) -> None:
    if src.train_wall_s is None:
        src.train_wall_s = finite_or_none(summary.get("train_wall_s", summary.get("wall_s")))
    if src.episodes is None:
        ep = finite_or_none(summary.get("episodes"))
        src.episodes = int(ep) if ep is not None else None
    src.train_cycle = src.train_cycle or summary.get("training_cycles") or summary.get("cycle")
    for key in CONVERGENCE_KEYS:
        if key in summary:  # the summary holds None for "never"; metrics leave those out
            src.info[key] = summary[key]


def _run_summary(run, uri: str) -> tuple[dict, Path | None]:
    """A train run's summary.json (from its output dir, else the store) and the folder it is in
    (the output dir, with the learning curve, when it is still on this machine)."""
    try:
        path = resolve_run(run.info.run_id, "summary.json", uri)
    except HevError:  # a run without one (failed early, or stored elsewhere): metrics only
        return {}, None
    return _read_json(path), path.parent


def _from_run(client, run, spec: str) -> PolicySource:
    agent = _agent_of_run(run)
    if agent is None:
        raise HevError(f"eval.runs: run '{spec}' names no agent (tag 'agent' or param 'agent.name'); "
                       "is it a train run?")
    uri = client.tracking_uri
    summary, train_dir = _run_summary(run, uri)
    src = PolicySource(name=agent, agent=agent, ref=str(resolve_run(run.info.run_id, "policy", uri)),
                       run_id=run.info.run_id, train_dir=train_dir,
                       train_cycle=run.data.tags.get("hev.training_cycles") or run.data.params.get("cycle.name"))
    m = run.data.metrics
    src.train_wall_s = finite_or_none(m.get("train_wall_s", m.get("wall_s")))
    ep = finite_or_none(m.get("episodes"))
    src.episodes = int(ep) if ep is not None else None
    for key in CONVERGENCE_KEYS:
        if key in m:
            src.info[key] = m[key]
    _from_summary(src, summary)
    src.reward_curve = _reward_history(client, run) or _learning_curve_file(train_dir)
    return src


def _from_path(pdir: Path, spec: str) -> PolicySource:
    meta = _read_json(pdir / "policy.json")
    agent = meta.get("agent")
    if not isinstance(agent, str) or not agent:
        raise HevError(f"eval.runs: {pdir / 'policy.json'} names no agent (not a policy written by hev train?)")
    train_dir = pdir.parent if (pdir.parent / "summary.json").exists() else None
    summary = _read_json(train_dir / "summary.json") if train_dir else {}
    run_id = summary.get("mlflow_run_id") if isinstance(summary.get("mlflow_run_id"), str) else None
    src = PolicySource(name=agent, agent=agent, ref=str(pdir), run_id=run_id, train_dir=train_dir)
    _from_summary(src, summary)
    src.reward_curve = _learning_curve_file(train_dir)
    return src


_RUN_ID = re.compile(r"^[0-9a-f]{32}$")


def _source_of_path(spec: str, p: Path, client) -> PolicySource:
    pdir = _policy_dir(p)
    if pdir is None:
        raise HevError(f"eval.runs: '{spec}' holds no policy (expected policy/ with policy.json and actor.pt)")
    src = _from_path(pdir, spec)
    if src.run_id and client is not None:  # learning curve from its run, when stored
        try:
            run = client.get_run(src.run_id)
            src.reward_curve = _reward_history(client, run) or src.reward_curve
        except Exception:  # a run from another store: the folder suffices
            pass
    return src


def _source_of_run_id(spec: str, client) -> PolicySource:
    if not _RUN_ID.match(spec):
        raise HevError(f"eval.runs: '{spec}' is neither an existing path nor an MLflow run id")
    if client is None:
        raise HevError(f"eval.runs: run id '{spec}' needs tracking (tracking.enabled=true)")
    try:
        run = client.get_run(spec)
    except Exception as exc:  # MlflowException: not in this store
        raise HevError(f"eval.runs: no run '{spec}' in the tracking store") from exc
    if run.data.tags.get("hev.stage") not in (None, "train"):
        raise HevError(f"eval.runs: run '{spec}' is a '{run.data.tags['hev.stage']}' run, not a train run")
    return _from_run(client, run, spec)


def _latest_per_agent(client, train_experiment: str, agents: list[str] | None) -> list[PolicySource]:
    exp = client.get_experiment_by_name(train_experiment)
    if exp is None:
        return []
    runs = client.search_runs([exp.experiment_id], filter_string="attributes.status = 'FINISHED'",
                              order_by=["attributes.start_time DESC"], max_results=1000)
    sources, seen = [], set()
    for run in runs:
        agent = _agent_of_run(run)
        if agent is None or agent in seen or (agents and agent not in agents):
            continue
        seen.add(agent)
        sources.append(_from_run(client, run, run.info.run_id))
    return sources


def _unique_names(sources: list[PolicySource]) -> None:
    """`agent`, or `agent-<run id prefix>` for an agent given twice or named like a baseline."""
    count: dict[str, int] = {}
    for s in sources:
        count[s.name] = count.get(s.name, 0) + 1
    for s in sources:
        if count[s.name] > 1 or s.name in BASELINES:
            s.name = f"{s.agent}-{(s.run_id or Path(s.ref).parent.name)[:8]}"
    if len({s.name for s in sources}) != len(sources):
        raise HevError("eval.runs: the same policy is named twice")


def resolve_sources(specs: list[str], client, train_experiment: str, agents: list[str] | None = None
                    ) -> list[PolicySource]:
    """The policies to evaluate; unique method names (`agent`, then `agent-<run id prefix>`)."""
    sources: list[PolicySource] = []
    for spec in map(str, specs):
        p = Path(spec).expanduser()
        sources.append(_source_of_path(spec, p, client) if p.exists() else _source_of_run_id(spec, client))
    if not specs and client is not None:
        sources = _latest_per_agent(client, train_experiment, agents)
    _unique_names(sources)
    return sources


def load(src: PolicySource):
    """The `hevems_cli.agents.Policy` of a source."""
    return load_policy(src.ref)


def split_sources(client, train_experiment: str, key: str, agents: list[str] | None = None) -> list[PolicySource]:
    """The policies trained on the split fold `key` (tag `hev.split`, set by `hev train split=...`):
    the latest FINISHED run of each (agent, seed), named `AGENT-sSEED`, in agent then seed order."""
    exp = client.get_experiment_by_name(train_experiment) if client is not None else None
    if exp is None:
        return []
    runs = client.search_runs([exp.experiment_id],
                              filter_string=f"attributes.status = 'FINISHED' and tags.`hev.split` = '{key}'",
                              order_by=["attributes.start_time DESC"], max_results=5000)
    latest: dict[tuple[str, str], object] = {}
    for run in runs:
        agent, seed = _agent_of_run(run), run.data.tags.get("hev.seed", run.data.params.get("seed", "0"))
        if agent is not None and (not agents or agent in agents):
            latest.setdefault((agent, seed), run)
    sources = []
    for (agent, seed), run in sorted(latest.items(), key=lambda kv: (kv[0][0], int(kv[0][1]))):
        src = _from_run(client, run, run.info.run_id)
        src.name = f"{agent}-s{seed}"
        src.info["seed"] = int(seed)
        sources.append(src)
    return sources
