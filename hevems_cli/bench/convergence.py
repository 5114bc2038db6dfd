"""`hev bench convergence`: how fast, and how close to DP, each agent gets on its training cycle,
under two training signals (issue 10, item 5; the seed's claim that DP expert guidance converges
faster and ends better than plain DDPG and DQL).

Jobs: ddpg_expert, ddpg, dql and bc (behaviour cloning of DP: the reference point) x seeds x
signals, where the signals are
  - `paper`: the seed's settings and reward (`experiment=paper`: power action, unshaped Eq. 10,
    discount 0.95, one env), the greedy actor evaluated after every episode;
  - `default`: `hev train`'s defaults (equivalence action, the feedback-shaped signal, rounds of
    8 envs), the greedy actor evaluated after every round.
Each job is `agents.trainer.train` of one config; the jobs run over 2 processes (spawn), one torch
thread each. Per run, from its learning curve's greedy evaluations (the actor alone on the
training cycle, SoC-corrected gap to DP's fuel): the first evaluation within 5 % and 3 % of DP
*at which the run is charge-sustaining* (|SoC_N - SoC_0| <= 0.02: a gap is only worth counting
where the SoC correction is small), its episode and training seconds; and the final gap
(the deployed policy at the end). The table: per agent and signal, median [min, max] over the
runs that reached each threshold, "n/N reached", and the final gap over all runs.

The full budget (the seed's 1000 episodes x 5 seeds x 4 agents x 2 signals) does not fit a 2-core
machine: `EPISODES` is the cut, stated in the table's header. `--quick`: 2 seeds, a few episodes
on the short cycle (`bench.short_cycle_csv`): a check that it all runs, not a result.
`--agents` runs some of the agents only; `--experts dp,sdp` runs each guided agent (ddpg_expert,
bc) once per expert source (`expert=NAME`, rows labelled `AGENT expert=NAME`; without it the
guided agents take the train config's default expert, DP).
"""

from __future__ import annotations

import datetime
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from hevems_cli.bench.harness import (
    exit_with_parent,
    load_now,
    machine,
    median_range,
    python,
    short_cycle_csv,
    version,
)
from hevems_cli.errors import HevError
from hevems_cli.io import write_json_atomic
from hevems_cli.metrics import CHARGE_SUSTAINING_SOC

AGENTS = ("ddpg_expert", "ddpg", "dql", "bc")
GUIDED = ("ddpg_expert", "bc")  # the agents that take an expert's actions
EXPERTS = ("dp", "logged", "sdp")  # conf/expert/NAME.yaml
SIGNALS = {
    "paper": ["experiment=paper", "train.eval_every=1"],  # one env: an evaluation per episode
    "default": [],  # rounds of 8 envs, an evaluation per round (train.eval_every=1)
}
# episodes per run, the cut of the seed's 1000: on the shared 2-core machine (each run got ~0.4 of a
# core) a paper-signal ddpg_expert run of 40 episodes took 367 s; 16 + 16 episodes x 4 agents x 5
# seeds measured to fit ~50 min there (BENCHMARKS.md, "Convergence")
EPISODES = {"paper": 16, "default": 16}
QUICK_EPISODES = {"paper": 3, "default": 8}
THRESHOLDS_PCT = (5.0, 3.0)
SOC_TOLERANCE = CHARGE_SUSTAINING_SOC  # charge-sustaining: |SoC_N - SoC_0| at most this
DEFAULT_SEEDS = 5
WORKERS = 2


# ---------------------------------------------------------------- counting (pure: tested)


def evaluations(curve_rows: list[dict]) -> list[dict]:
    """The greedy evaluations of a learning curve (the rows with an `eval_soc_final`; their gap is
    NaN after a dead end), as {episode, wall_s, gap_pct, soc_final}, in episode order."""
    out = []
    for r in curve_rows:
        soc = r.get("eval_soc_final")
        if soc is None or not np.isfinite(soc):
            continue
        out.append({"episode": int(r["episode"]), "wall_s": float(r["wall_s"]),
                    "gap_pct": float(r.get("eval_gap_to_dp_pct", float("nan"))), "soc_final": float(soc)})
    return sorted(out, key=lambda e: e["episode"])


def charge_sustaining(soc_final: float, soc_initial: float, tol: float = SOC_TOLERANCE) -> bool:
    return abs(soc_final - soc_initial) <= tol + 1e-12


def first_reached(history: list[dict], pct: float, soc_initial: float, tol: float = SOC_TOLERANCE) -> dict | None:
    """The first evaluation within `pct` % of DP at which the run is charge-sustaining (a NaN gap,
    a dead end, never counts); None: not within the budget."""
    for e in history:
        gap = e["gap_pct"]
        if np.isfinite(gap) and gap <= pct and charge_sustaining(e["soc_final"], soc_initial, tol):
            return e
    return None


def run_figures(history: list[dict], soc_initial: float, final_gap_pct: float, final_soc: float) -> dict:
    """A run's row of figures: episodes and seconds to each threshold (None: not reached), final gap."""
    out = {"final_gap_pct": float(final_gap_pct), "final_soc": float(final_soc),
           "final_charge_sustaining": charge_sustaining(final_soc, soc_initial), "evaluations": len(history)}
    for pct in THRESHOLDS_PCT:
        hit = first_reached(history, pct, soc_initial)
        out[f"episodes_to_{pct:g}pct"] = hit["episode"] if hit else None
        out[f"wall_s_to_{pct:g}pct"] = hit["wall_s"] if hit else None
    return out


def summary_rows(runs: list[dict]) -> list[dict]:
    """One row per (agent, signal) in order of first appearance: the table's cells."""
    keys = list(dict.fromkeys((r["agent"], r["signal"]) for r in runs))
    rows = []
    for agent, signal in keys:
        rs = [r for r in runs if r["agent"] == agent and r["signal"] == signal]
        row = {"agent": agent, "signal": signal, "runs": len(rs)}
        for pct in THRESHOLDS_PCT:
            e = [r[f"episodes_to_{pct:g}pct"] for r in rs]
            row[f"reached_{pct:g}pct"] = sum(x is not None for x in e)
            row[f"episodes_to_{pct:g}pct"] = median_range(e, ".0f")
            row[f"wall_s_to_{pct:g}pct"] = median_range([r[f"wall_s_to_{pct:g}pct"] for r in rs], ".0f")
        row["final_gap_pct"] = median_range([r["final_gap_pct"] for r in rs], ".2f")
        row["final_charge_sustaining"] = sum(bool(r["final_charge_sustaining"]) for r in rs)
        rows.append(row)
    return rows


def table(rows: list[dict]) -> str:
    head = ("| agent | signal | episodes to 5 % | reached | s to 5 % | episodes to 3 % | reached | s to 3 % | "
            "final gap % | final SoC within 0.02 |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    lines = [head]
    for r in rows:
        n = r["runs"]
        lines.append(f"| {r['agent']} | {r['signal']} | {r['episodes_to_5pct']} | {r['reached_5pct']}/{n} | "
                     f"{r['wall_s_to_5pct']} | {r['episodes_to_3pct']} | {r['reached_3pct']}/{n} | "
                     f"{r['wall_s_to_3pct']} | {r['final_gap_pct']} | {r['final_charge_sustaining']}/{n} |")
    return "\n".join(lines)


# ---------------------------------------------------------------- runs


def cycle_overrides(quick: bool, where: Path) -> list[str]:
    """The training cycle as overrides: the short cycle (written under `where`) with `quick`, else
    the training cycle of `hev bench train`."""
    if quick:
        return ["cycle=file", f"cycle.path={short_cycle_csv(where)}", "cycle.name=short"]
    from hevems_cli.bench.train import _training_cycle

    return [f"cycle={_training_cycle()}"]


def job_overrides(agent: str | list[str], signal: str, seed: int, episodes: int, cycle: list[str]) -> list[str]:
    # train.deploy=last: the final gap is the last network's, what learning reached (experiment=paper
    # deploys its best evaluation, which the history shows anyway)
    agent_args = agent if isinstance(agent, list) else [f"agent={agent}"]
    return [*SIGNALS[signal], *agent_args, f"seed={seed}", f"train.episodes={episodes}", *cycle,
            "tracking.enabled=false", "train.plots=false", "train.threads=1", "dp.progress=false", "train.deploy=last"]


def one_run(args) -> dict:
    """One training run (in a worker process): its evaluations and figures."""
    agent, signal, seed, overrides = args
    os.environ["HEV_NO_PROGRESS"] = "1"
    torch.set_num_threads(1)
    from hevems_cli.agents.trainer import train
    from hevems_cli.configs import compose_typed

    cfg = compose_typed("train", overrides)
    t0 = time.perf_counter()
    result = train(cfg)
    s = result.summary
    history = evaluations(result.curve.to_dict("records"))
    load = load_now()
    return {"agent": agent, "signal": signal, "seed": seed, "episodes": s["episodes"], "train_wall_s": s["train_wall_s"],
            "process_wall_s": time.perf_counter() - t0, "load_at_end": load, "history": history,
            **run_figures(history, cfg.problem.soc_initial, s["gap_to_dp_pct"], s["soc_final"])}


def warm_dp(jobs: list[tuple]) -> None:
    """DP's references (and expert actions: the SDP's solution for expert=sdp) once per signal and
    expert before the pool: the cache, not each worker, pays."""
    from hevems_cli.agents.data import build_training_data
    from hevems_cli.configs import compose_typed

    seen = set()
    for agent, signal, _, overrides in jobs:
        key = (signal, tuple(o for o in overrides if o.startswith("expert=")))
        if key not in seen and agent.split()[0] in GUIDED:
            seen.add(key)
            build_training_data(compose_typed("train", overrides), need_expert=True)


def run_jobs(jobs: list[tuple], workers: int, journal: Path | None = None) -> list[dict]:
    """The runs in the jobs' order; a progress bar (with ETA) over finished runs (off with
    HEV_NO_PROGRESS). Each finished run is appended to `journal` (JSON lines) at once, so a bench
    stopped early keeps what it measured (`table_from_journal`)."""
    import json

    from tqdm import tqdm

    bar = tqdm(total=len(jobs), unit="run", desc="bench convergence", disable=bool(os.environ.get("HEV_NO_PROGRESS")))

    def done(run: dict) -> dict:
        if journal is not None:
            with open(journal, "a") as f:
                f.write(json.dumps(run) + "\n")
        bar.update()
        return run

    if workers <= 1:
        out = [done(one_run(j)) for j in jobs]
        bar.close()
        return out
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=exit_with_parent) as pool:
        futures = {pool.submit(one_run, j): i for i, j in enumerate(jobs)}
        out: list[dict | None] = [None] * len(jobs)
        for f in as_completed(futures):
            out[futures[f]] = done(f.result())
    bar.close()
    return out


def table_from_journal(journal: Path) -> str:
    """The table of the runs a (possibly stopped) bench wrote to its journal."""
    import json

    runs = [json.loads(ln) for ln in Path(journal).read_text().splitlines() if ln.strip()]
    return table(summary_rows(in_table_order(runs)))


def in_table_order(runs: list[dict]) -> list[dict]:
    """By signal (SIGNALS' order), agent (AGENTS' order, then the expert's label), seed."""
    def key(r):
        return (list(SIGNALS).index(r["signal"]), AGENTS.index(r["agent"].split()[0]), r["agent"], r["seed"])

    return sorted(runs, key=key)


def _chosen(value: str | None, allowed: tuple, option: str) -> list[str]:
    if not value:
        return []
    names = [s.strip() for s in value.split(",") if s.strip()]
    unknown = [s for s in names if s not in allowed]
    if unknown or not names:
        raise HevError(f"{option} '{value}': each must be one of {', '.join(allowed)}")
    return names


def agent_jobs(agents: str | None, experts: str | None) -> list[tuple[str, list[str]]]:
    """(row label, extra overrides) per agent run of one seed and signal: each agent of `--agents`
    (all of AGENTS when not given) and, for a guided agent, each expert of `--experts`."""
    names = _chosen(agents, AGENTS, "--agents") or list(AGENTS)
    sources = _chosen(experts, EXPERTS, "--experts")
    out = []
    for a in names:
        if a in GUIDED and sources:
            out += [(f"{a} expert={e}", [f"agent={a}", f"expert={e}"]) for e in sources]
        else:
            out.append((a, [f"agent={a}"]))
    return out


def _machine() -> str:
    return machine(f"torch {torch.__version__} (1 thread per run, {WORKERS} runs at a time)", version(np), python(),
                   load=True)


def chosen_signals(signals: str | None) -> list[str]:
    """The signals `--signals` names (all of SIGNALS when not given), in SIGNALS' order."""
    if not signals:
        return list(SIGNALS)
    names = [s.strip() for s in signals.split(",") if s.strip()]
    unknown = [s for s in names if s not in SIGNALS]
    if unknown or not names:
        raise HevError(f"--signals '{signals}': each must be one of {', '.join(SIGNALS)}")
    return [s for s in SIGNALS if s in names]


def main(json_path: str | None = None, quick: bool = False, seeds: int | None = None,
         signals: str | None = None, agents: str | None = None, experts: str | None = None) -> dict:
    sigs = chosen_signals(signals)
    runs_of = agent_jobs(agents, experts)
    n_seeds = seeds or (2 if quick else DEFAULT_SEEDS)
    episodes = QUICK_EPISODES if quick else EPISODES
    command = ("hev bench convergence" + (" --quick" if quick else "") + (f" --seeds {seeds}" if seeds else "")
               + (f" --signals {','.join(sigs)}" if signals else "") + (f" --agents {agents}" if agents else "")
               + (f" --experts {experts}" if experts else "") + (f" --json {json_path}" if json_path else ""))
    where = Path(tempfile.mkdtemp(prefix="hev-bench-convergence-"))
    cycle = cycle_overrides(quick, where)
    date = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    print(f"machine: {_machine()}\ncommand: {command}\ndate: {date}\ntraining cycle: {cycle[-1].split('=')[-1]}")
    sys.stdout.flush()
    # seed by seed: a bench stopped early has every agent and signal with fewer seeds
    jobs = [(label, sig, s, job_overrides(extra, sig, s, episodes[sig], cycle))
            for s in range(n_seeds) for sig in sigs for label, extra in runs_of]
    journal = Path(json_path).with_suffix(".runs.jsonl") if json_path else where / "runs.jsonl"
    journal.unlink(missing_ok=True)
    print(f"each finished run: {journal}")
    t0 = time.perf_counter()
    warm_dp(jobs)
    runs = in_table_order(run_jobs(jobs, WORKERS, journal))
    wall = time.perf_counter() - t0
    rows = summary_rows(runs)
    budget = ", ".join(f"{sig} {episodes[sig]} episodes" for sig in sigs)
    print(f"\n{n_seeds} seeds per agent and signal; budget per run (of the seed's 1000): {budget}. Thresholds: "
          f"the first greedy evaluation within 5 % / 3 % of DP (SoC-corrected) with |SoC_N - SoC_0| <= {SOC_TOLERANCE}; "
          f"median [min, max] over the runs that reached it; seconds are training time with {WORKERS} runs at a time")
    print(table(rows))
    print(f"\nbench {wall:.0f} s")
    result = {"machine": _machine(), "command": command, "date": date, "cycle": cycle, "episodes": episodes,
              "seeds": n_seeds, "soc_tolerance": SOC_TOLERANCE, "rows": rows, "runs": runs, "bench_wall_s": wall}
    if json_path:
        write_json_atomic(Path(json_path), result)
    sys.stdout.flush()
    return result


if __name__ == "__main__":  # pragma: no cover
    main(*(sys.argv[1:2] or [None]))
