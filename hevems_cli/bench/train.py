"""`hev bench train`: environment steps/s, gradient updates/s, and episodes (and wall-clock time)
until the greedy actor is within 5 % and 3 % of DP (SoC-corrected) on the training cycle.

1. Environment, on the training cycle (cycle1 when the catalog has it, else UDDS), requests from
   a charge-sustaining feedback (P_d + 20 kW (0.6 - SoC): mostly feasible) and uniform random
   ones on [action_low_w, P_max] (many projected): transitions per second of the vectorised core
   with B = 1, 8, 64 envs and of the gymnasium wrapper (one env, one Python call per step); the
   ratio is core / wrapper in the same run.
2. Gradient updates per second (one torch thread, batch 64, the default networks): DDPG,
   ddpg_expert (+ behaviour cloning with the Q-filter), DQL, uniform and prioritised replay;
   ratio against DDPG with uniform replay.
3. Convergence: `train()` of ddpg_expert, ddpg and dql with the `demo` experiment's settings and
   96 episodes on the training cycle, 3 seeds, two runs at a time (--quick: 1 seed, 24 episodes,
   one at a time); the greedy actor evaluated after every round of 8 episodes; episodes and
   training seconds until within 5 % / 3 % with its final SoC inside the SoC correction's range
   ("-": not within the budget), the final gap, and the 1-minute load average at the end of the
   run (the machine is shared). Then the same with one env (the actor evaluated after every
   episode) for the first 16 episodes (--quick: 8), which resolves what rounds of 8 cannot.
   Ratios: episodes to 3 % against ddpg_expert's.
Sections 1 and 2 run `--repeats` times (default 3): figures are the median over the repeats, each
ratio (taken within one repeat) median [min, max].
4. (not with --quick) the seed's 1000-episode ddpg_expert run (`experiment=paper`) on the
   training cycle, stopped at 30 min (`train.max_wall_s`): its wall time, or the time the
   measured episodes/s project.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from hevems_cli.bench.harness import (
    DEFAULT_REPEATS,
    cell,
    exit_with_parent,
    load_now,
    machine,
    median_or_none,
    python,
    spread,
    spread_text,
    version,
)
from hevems_cli.configs import compose_typed
from hevems_cli.io import atomic_write, write_json_atomic

AGENTS = ("ddpg_expert", "ddpg", "dql")


def _machine() -> str:
    return machine(f"torch {torch.__version__} ({torch.get_num_threads()} thread)", version(np), python(), load=True)


def _compose(overrides: list[str]):
    return compose_typed("train", overrides)


def _training_cycle() -> str:
    from hevems_cli.agents.data import resolve_cycle

    try:
        resolve_cycle("cycle1", "data/catalog")
        return "cycle1"
    except Exception:  # no catalog here: a shipped cycle instead
        return "udds"


# ---------------------------------------------------------------- 1. environment


def bench_env(cycle: str, quick: bool) -> list[dict]:
    from hevems_cli.agents.data import resolve_cycle
    from hevems_cli.configs.common import ProblemConfig, VehicleConfig
    from hevems_cli.configs.train import EnvConfig
    from hevems_cli.env import HevEnv, TrainingSet, VecEnv, obs_spec
    from hevems_cli.model.api import prepare_steps
    from hevems_cli.model.build import build_powertrain

    pt = build_powertrain(VehicleConfig())
    problem = ProblemConfig()
    steps = prepare_steps(pt, resolve_cycle(cycle, "data/catalog"))
    data = TrainingSet.from_steps([steps])
    spec = obs_spec(EnvConfig(), problem.soc_ref)
    low = -6000.0
    rng = np.random.default_rng(0)
    rows = []
    budget = 0.5 if quick else 2.0

    def request(kind, k, soc, b):
        if kind == "feedback":
            return np.maximum(0.0, data.pd[np.minimum(k, steps.n - 1)] + 20000.0 * (0.6 - soc))
        return rng.uniform(low, pt.pe_max_w, b)

    for kind in ("feedback", "random"):
        for b in (1, 8, 64):
            env = VecEnv(pt, data, spec, problem, b)
            n, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < budget:
                env.reset(np.zeros(b, np.int64))
                while env.active.any():
                    env.step(request(kind, env.k, env.soc, b))
                    n += b
            rows.append({"what": f"core B={b}", "requests": kind, "steps_per_s": n / (time.perf_counter() - t0)})
        gym_env = HevEnv(pt, data, spec, problem, action_low_w=low)
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < budget:
            gym_env.reset(seed=0)
            done = False
            while not done:
                w = float(request(kind, np.array([gym_env.core.k[0]]), gym_env.core.soc, 1)[0])
                u = 2.0 * (w - low) / (pt.pe_max_w - low) - 1.0
                _, _, done, _, _ = gym_env.step(np.array([u], np.float32))
                n += 1
        base = n / (time.perf_counter() - t0)
        rows.append({"what": "gymnasium wrapper", "requests": kind, "steps_per_s": base})
        for r in rows:
            if r["requests"] == kind:
                r["ratio_vs_wrapper"] = r["steps_per_s"] / base
    return rows


# ---------------------------------------------------------------- 2. updates


def bench_updates(quick: bool) -> list[dict]:
    from hevems_cli.agents.registry import make_agent
    from hevems_cli.configs.train import AGENT_SCHEMAS, AgentName

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    n_updates = 300 if quick else 1500
    rows = []
    for name in AGENTS:
        for per in (False, True):
            agent = make_agent(AGENT_SCHEMAS[AgentName(name)](prioritized=per, memory_size=20000), 4, 57000.0, 1)
            m = 20000
            agent.replay.add(rng.normal(size=(m, 4)), rng.uniform(-1, 1, m) if name != "dql" else rng.integers(0, 24, m),
                             -rng.random(m), rng.normal(size=(m, 4)), np.zeros(m), rng.uniform(-1, 1, m))
            for _ in range(50):
                agent.update(rng, 0.1)
            t0 = time.perf_counter()
            for _ in range(n_updates):
                agent.update(rng, 0.1)
            rows.append({"agent": name, "replay": "prioritised" if per else "uniform",
                         "updates_per_s": n_updates / (time.perf_counter() - t0)})
    base = rows[2]["updates_per_s"]  # ddpg, uniform
    for r in rows:
        r["ratio_vs_ddpg_uniform"] = r["updates_per_s"] / base
    return rows


def repeated(bench, repeats: int, keys: tuple[str, str], value: str, ratio: str, warm_up: bool = False) -> list[dict]:
    """`bench()` run `repeats` times (after one discarded run when `warm_up`: numba's compilation
    would otherwise be timed in the first); one row per (keys): `value` the median over the
    repeats, `ratio` too, with `<ratio>_spread` and `<ratio>_text` (median [min, max])."""
    if warm_up:
        bench()
    runs = [bench() for _ in range(repeats)]
    rows = []
    for i, first in enumerate(runs[0]):
        same = [run[i] for run in runs]
        assert all(tuple(r[k] for k in keys) == tuple(first[k] for k in keys) for r in same)
        ratios = [r[ratio] for r in same]
        rows.append({**{k: first[k] for k in keys}, value: statistics.median(r[value] for r in same),
                     ratio: statistics.median(ratios), f"{ratio}_spread": spread(ratios),
                     f"{ratio}_text": spread_text(ratios)})
    return rows


# ---------------------------------------------------------------- 3. convergence


def _train(cfg, out: Path) -> dict:
    """The library's training run (no stage outputs); its learning curve kept under `out`."""
    from hevems_cli.agents.trainer import train

    result = train(cfg)
    atomic_write(out / "learning_curve.csv", lambda q: result.curve.to_csv(q, index=False))
    return result.summary


def _one_run(args) -> dict:
    agent, seed, cycle, overrides, out = args
    os.environ["HEV_NO_PROGRESS"] = "1"
    cfg = _compose(["experiment=demo", f"agent={agent}", f"cycle={cycle}", f"seed={seed}", "tracking.enabled=false",
                    *overrides])
    s = _train(cfg, Path(out))
    load = load_now()
    return {"agent": agent, "seed": seed, "load_at_end": load, "episodes": s["episodes"], "train_wall_s": s["train_wall_s"],
            "updates": s["updates"], "episodes_to_5pct": s["episodes_to_5pct"], "wall_s_to_5pct": s["wall_s_to_5pct"],
            "episodes_to_3pct": s["episodes_to_3pct"], "wall_s_to_3pct": s["wall_s_to_3pct"],
            "gap_to_dp_pct": s["gap_to_dp_pct"], "soc_final": s["soc_final"], "fuel_corrected_g": s["fuel_corrected_g"],
            "dp_fuel_g": s["dp_fuel_g"], "out_dir": out}


def bench_convergence(cycle: str, seeds, overrides: list[str], out_root: Path, workers: int) -> list[dict]:
    jobs = [(a, s, cycle, overrides, str(out_root / f"{a}_seed{s}")) for s in seeds for a in AGENTS]
    if workers > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=exit_with_parent) as pool:
            return list(pool.map(_one_run, jobs))
    return [_one_run(j) for j in jobs]


def _print_convergence(title: str, conv: list[dict]) -> dict:
    print(f"\n{title}")
    print("| agent | seed | episodes | train s | to 5 %: episodes | s | to 3 %: episodes | s | final gap % | "
          "final SoC | load |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in conv:
        print(f"| {r['agent']} | {r['seed']} | {r['episodes']} | {r['train_wall_s']:.0f} | "
              f"{cell(r['episodes_to_5pct'])} | {cell(r['wall_s_to_5pct'], 0)} | {cell(r['episodes_to_3pct'])} | "
              f"{cell(r['wall_s_to_3pct'], 0)} | {r['gap_to_dp_pct']:.2f} | {r['soc_final']:.3f} | "
              f"{r['load_at_end']:.1f} |")
    summary = {}
    for a in AGENTS:
        rs = [r for r in conv if r["agent"] == a]
        summary[a] = {"median_episodes_to_5pct": median_or_none([r["episodes_to_5pct"] for r in rs]),
                      "median_episodes_to_3pct": median_or_none([r["episodes_to_3pct"] for r in rs]),
                      "median_wall_s_to_3pct": median_or_none([r["wall_s_to_3pct"] for r in rs]),
                      "reached_3pct": sum(r["episodes_to_3pct"] is not None for r in rs), "runs": len(rs),
                      "median_final_gap_pct": median_or_none([r["gap_to_dp_pct"] for r in rs])}
    ref = summary["ddpg_expert"]["median_episodes_to_3pct"]
    print("\n| agent | runs within 3 % | median episodes to 5 % | to 3 % | median s to 3 % | median final gap % | "
          "episodes to 3 % vs ddpg_expert |\n|---|---:|---:|---:|---:|---:|---:|")
    for a, s in summary.items():
        e3 = s["median_episodes_to_3pct"]
        ratio = f"{e3 / ref:.1f}x" if e3 is not None and ref else "-"
        print(f"| {a} | {s['reached_3pct']}/{s['runs']} | {cell(s['median_episodes_to_5pct'])} | {cell(e3)} | "
              f"{cell(s['median_wall_s_to_3pct'], 0)} | {cell(s['median_final_gap_pct'], 2)} | {ratio} |")
    return summary


def bench_paper(cycle: str, out_root: Path) -> dict:
    os.environ["HEV_NO_PROGRESS"] = "1"
    cfg = _compose(["experiment=paper", "agent=ddpg_expert", f"cycle={cycle}", "tracking.enabled=false",
                    "train.max_wall_s=1800", "train.eval_every=50"])
    s = _train(cfg, out_root / "paper_ddpg_expert")
    return {"episodes": s["episodes"], "episodes_planned": s["episodes_planned"], "train_wall_s": s["train_wall_s"],
            "projected_1000_episodes_s": s["train_wall_s"] / max(s["episodes"], 1) * 1000,
            "gap_to_dp_pct": s["gap_to_dp_pct"], "updates": s["updates"]}


# ---------------------------------------------------------------- report


def main(json_path: str | None = None, quick: bool = False, repeats: int | None = None) -> dict:
    torch.set_num_threads(1)
    cycle = _training_cycle()
    repeats = repeats or DEFAULT_REPEATS
    command = ("hev bench train" + (" --quick" if quick else "") + f" --repeats {repeats}"
               + (f" --json {json_path}" if json_path else ""))
    machine = _machine()
    print(f"machine: {machine}\ncommand: {command}\ntraining cycle: {cycle}\n")
    t0 = time.perf_counter()
    env_rows = repeated(lambda: bench_env(cycle, quick), repeats, ("what", "requests"), "steps_per_s",
                        "ratio_vs_wrapper", warm_up=True)
    print(f"{repeats} repeat(s): median; ratios median [min, max] over the repeats")
    print("| environment | requests | transitions/s | vs wrapper |\n|---|---|---:|---:|")
    for r in env_rows:
        print(f"| {r['what']} | {r['requests']} | {r['steps_per_s']:,.0f} | {r['ratio_vs_wrapper_text']} |")
    upd_rows = repeated(lambda: bench_updates(quick), repeats, ("agent", "replay"), "updates_per_s",
                        "ratio_vs_ddpg_uniform")
    print("\n| agent | replay | updates/s | vs ddpg uniform |\n|---|---|---:|---:|")
    for r in upd_rows:
        print(f"| {r['agent']} | {r['replay']} | {r['updates_per_s']:,.0f} | {r['ratio_vs_ddpg_uniform_text']} |")
    out_root = Path(tempfile.mkdtemp(prefix="hev-bench-train-")) if json_path is None else \
        Path(json_path).resolve().with_suffix("").with_name(Path(json_path).stem + "_runs")
    workers = 1 if quick else min(2, os.cpu_count() or 1)
    seeds = (0,) if quick else (0, 1, 2)
    conv = bench_convergence(cycle, seeds, ["train.episodes=24" if quick else "train.episodes=96"],
                             out_root / "rounds8", workers)
    summary = _print_convergence(
        f"convergence on {cycle} (experiment=demo, {conv[0]['episodes']} episodes, rounds of 8 envs: the greedy actor "
        f"after every 8 episodes; {workers} run(s) at a time; seconds are training time):", conv)
    early = bench_convergence(cycle, seeds, ["train.episodes=8" if quick else "train.episodes=16", "train.num_envs=1",
                                             "train.eval_every=1"],
                              out_root / "envs1", workers)
    early_summary = _print_convergence(
        f"early convergence on {cycle} (one env: the greedy actor after every episode):", early)
    result = {"machine": machine, "command": command, "cycle": cycle, "env": env_rows, "updates": upd_rows,
              "convergence": conv, "convergence_summary": summary, "early": early, "early_summary": early_summary}
    if not quick:
        paper = bench_paper(cycle, out_root)
        result["paper_1000"] = paper
        print(f"\nseed's run (experiment=paper, ddpg_expert, {cycle}): {paper['episodes']} of "
              f"{paper['episodes_planned']} episodes in {paper['train_wall_s']:.0f} s "
              f"(1000 episodes: {paper['projected_1000_episodes_s'] / 60:.1f} min), "
              f"final gap {paper['gap_to_dp_pct']:.2f} %")
    result["bench_wall_s"] = time.perf_counter() - t0
    print(f"\nruns and learning curves under {out_root}; bench {result['bench_wall_s']:.0f} s")
    if json_path:
        write_json_atomic(Path(json_path), result)
    sys.stdout.flush()
    return result


if __name__ == "__main__":  # pragma: no cover
    main(*(sys.argv[1:2] or [None]))
