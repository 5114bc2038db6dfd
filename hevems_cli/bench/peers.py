"""`hev bench peers`: our agents beside Stable-Baselines3's on the same env and step budget.

Everything runs in this one command, on the training cycle UDDS, under the seed's settings
(`experiment=paper`: lr 1e-3, discount 0.95, replay 2000, batch 64, state (v, a, SoC), reward
seed Eq. 10 unshaped, action [0, P_max]):

- ours: `agents.trainer.train` of ddpg, ddpg_expert and dql with `experiment=paper`;
- SB3 (the optional extra `.[peers]`, never a runtime dependency): DDPG, TD3, SAC and DQN on our
  gymnasium `env.HevEnv` (one env, action u in [-1, 1] -> [0, P_max]; DQN over the same 24
  levels as our DQL), once with the seed's settings and once with each library default.

Each run gets the same number of env steps (episodes x the cycle's steps). After every episode
the deterministic (greedy) policy drives the cycle from SoC_0 and is scored with our DP reference
(`DPReference`: SoC-corrected fuel, % of DP): the table's final figures, and the first episode
(and wall-clock second, training plus evaluations so far) within 5 % / 3 % of DP with the final
SoC inside the correction's range. Ours evaluate once per round of `train.num_envs` episodes.

`--search N` (`bench.peer_search`) tunes ours and SB3's DDPG / TD3 by the same Optuna search first.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from hevems_cli.agents.data import TrainingData, build_training_data
from hevems_cli.agents.trainer import train
from hevems_cli.bench.harness import cell, exit_with_parent, machine, version
from hevems_cli.configs import compose_typed
from hevems_cli.dp import solve_cached
from hevems_cli.env import HevEnv, obs_spec
from hevems_cli.io import write_json_atomic

try:  # the optional extra: without it the bench says how to install it (main)
    import stable_baselines3 as sb3
    from stable_baselines3.common.callbacks import BaseCallback
except ImportError:  # pragma: no cover - depends on the environment
    sb3 = None
    BaseCallback = object

SB3_MISSING = 'hev bench peers: needs the optional extra: pip install "hevems[peers]"'
CYCLE = "udds"
OURS = ("ddpg", "ddpg_expert", "dql")
PEERS = ("DDPG", "TD3", "SAC", "DQN")
DQN_LEVELS = 24  # as our DQL (DQLConfig.n_actions)


@dataclass
class Problem:
    """The seed's problem on the training cycle: config, DP reference, observation."""

    cfg: object  # TrainConfig of experiment=paper
    td: TrainingData
    spec: object  # ObsSpec
    dp_cost_g: float  # DP's running cost (seed Eq. 10) on the cycle

    @classmethod
    def build(cls, episodes: int) -> Problem:
        cfg = _paper_cfg("ddpg_expert", episodes)
        td = build_training_data(cfg, need_expert=True)
        dp = solve_cached(cfg.vehicle, td.cycles[0], cfg.problem, cfg.dp, cfg.dp.cache_dir)
        return cls(cfg, td, obs_spec(cfg.env, cfg.problem.soc_ref), float(dp.trajectory["cost"].sum()))

    def gym_env(self) -> HevEnv:
        c = self.cfg
        return HevEnv(self.td.pt, self.td.training_set, self.spec, c.problem, c.env.reward_scale_g, c.env.dead_end_penalty_g,
                      action_low_w=0.0)

    def steps_per_episode(self) -> int:
        return int(self.td.training_set.length[0])


def _paper_cfg(agent: str, episodes: int, seed: int = 0, extra: tuple[str, ...] = ()):
    return compose_typed("train", ["experiment=paper", f"agent={agent}", f"cycle={CYCLE}", f"seed={seed}",
                                   f"train.episodes={episodes}", "train.eval_every=1", "train.plots=false",
                                   # the last network, as SB3's learn() leaves it (experiment=paper
                                   # deploys its best evaluation)
                                   "train.deploy=last", "tracking.enabled=false", *extra])


class DiscreteHevEnv(gym.ActionWrapper):
    """`HevEnv` with n levels evenly on [0, P_max] (level i -> u = 2 i / (n - 1) - 1)."""

    def __init__(self, env: HevEnv, n: int):
        super().__init__(env)
        self.n = n
        self.action_space = gym.spaces.Discrete(n)

    def action(self, a):
        return np.array([2.0 * int(a) / (self.n - 1) - 1.0], np.float32)


def greedy_score(p: Problem, env: gym.Env, act) -> dict:
    """One greedy episode on the cycle from SoC_0: fuel, final SoC, % of DP, Eq. 10 cost vs DP."""
    obs, _ = env.reset(options={"cycle": 0})
    fuel_g = cost_g = 0.0
    done, dead = False, False
    info = {"soc": p.cfg.problem.soc_initial}
    while not done:
        obs, _, done, _, info = env.step(act(obs))
        fuel_g += info["fuel_g"]
        cost_g += info["cost_g"]
        dead |= info["dead_end"]
    ref = p.td.refs[0]
    soc = float(info["soc"])
    return {"fuel_g": fuel_g, "soc_final": soc, "gap_to_dp_pct": float("nan") if dead else ref.gap_pct(fuel_g, soc),
            "cost_vs_dp_pct": 100.0 * (cost_g - p.dp_cost_g) / p.dp_cost_g,
            "soc_in_range": bool(ref.soc_in_range(soc, p.cfg.train.soc_correction_span))}


class EpisodeEval(BaseCallback):
    """After every training episode: the greedy policy's score; the first episode within 5 / 3 %."""

    def __init__(self, p: Problem, eval_env: gym.Env):
        super().__init__()
        self.p, self.eval_env = p, eval_env
        self.episode, self.t0, self.last = 0, time.perf_counter(), None
        self.reached: dict[int, tuple[int, float]] = {}

    def _on_step(self) -> bool:
        if not self.locals["dones"][0]:
            return True
        self.episode += 1
        self.last = greedy_score(self.p, self.eval_env, lambda o: self.model.predict(o, deterministic=True)[0])
        for pct in (5, 3):
            if pct not in self.reached and self.last["soc_in_range"] and self.last["gap_to_dp_pct"] <= pct:
                self.reached[pct] = (self.episode, time.perf_counter() - self.t0)
        return True


def sb3_model(method: str, settings: str, env: gym.Env, seed: int, params: dict | None = None):
    """SB3's `method` with the seed's settings or the library's defaults (`settings`); `params`
    (a search trial's keyword arguments, `bench.peer_search`) replace those."""
    cls = getattr(sb3, method)
    kw = {"learning_rate": 1e-3, "gamma": 0.95, "buffer_size": 2000, "batch_size": 64} if settings == "seed" else {}
    if method == "DQN" and settings == "seed":  # the seed's epsilon: from 1 to 0.02 as our DQL (fraction 0.5)
        kw.update(exploration_initial_eps=1.0, exploration_final_eps=0.02, exploration_fraction=0.5)
    kw.update(params or {})
    return cls("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kw)


def run_peer(p: Problem, method: str, settings: str, episodes: int, seed: int, params: dict | None = None) -> dict:
    env = p.gym_env() if method != "DQN" else DiscreteHevEnv(p.gym_env(), DQN_LEVELS)
    eval_env = p.gym_env() if method != "DQN" else DiscreteHevEnv(p.gym_env(), DQN_LEVELS)
    env.reset(seed=seed, options={"cycle": 0})
    model = sb3_model(method, settings, env, seed, params)
    cb = EpisodeEval(p, eval_env)
    steps = episodes * p.steps_per_episode()
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=cb)
    wall = time.perf_counter() - t0
    return _row(f"SB3 {method}", settings, cb.last, wall, steps, cb.reached)


def run_ours(p: Problem, agent: str, episodes: int, seed: int, extra: tuple[str, ...] = ()) -> dict:
    """Our `agent` under experiment=paper; `extra`: overrides on top (a search trial's)."""
    t0 = time.perf_counter()
    r = train(_paper_cfg(agent, episodes, seed, extra), data=p.td)
    wall = time.perf_counter() - t0
    s = r.summary
    score = greedy_score(p, p.gym_env(), _our_greedy(r.agent, p))
    reached = {pct: (s[f"episodes_to_{pct}pct"], s[f"wall_s_to_{pct}pct"]) for pct in (5, 3)
               if s[f"episodes_to_{pct}pct"] is not None}
    return _row(f"ours {agent}", "seed", score, wall, s["env_steps"], reached)


def _our_greedy(agent, p: Problem):
    """Our agent's greedy request (W) as the gym env's unit action."""
    high = float(p.td.pt.pe_max_w)

    def act(obs):
        request_w, _ = agent.act(obs[None, :].astype(np.float32), np.zeros(1), None, explore=False)
        return np.array([2.0 * float(np.clip(request_w[0], 0.0, high)) / high - 1.0], np.float32)

    return act


def _row(method: str, settings: str, score: dict | None, wall_s: float, env_steps: int, reached: dict) -> dict:
    score = score or {"gap_to_dp_pct": float("nan"), "soc_final": float("nan"), "cost_vs_dp_pct": float("nan")}
    return {"method": method, "settings": settings, "gap_to_dp_pct": score["gap_to_dp_pct"],
            "soc_final": score["soc_final"], "soc_in_range": bool(score.get("soc_in_range", False)),
            "cost_vs_dp_pct": score["cost_vs_dp_pct"], "wall_s": wall_s,
            "env_steps": int(env_steps), "env_steps_per_s": env_steps / max(wall_s, 1e-9),
            **{f"episodes_to_{pct}pct": reached.get(pct, (None, None))[0] for pct in (5, 3)},
            **{f"wall_s_to_{pct}pct": reached.get(pct, (None, None))[1] for pct in (5, 3)}}


def print_table(rows: list[dict]) -> None:
    print("| method | settings | gap to DP % | final SoC | Eq. 10 cost vs DP % | wall s | env steps/s | "
          "episodes to 5 % | to 3 % | s to 5 % | s to 3 % |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        # outside the SoC correction's range the % of DP is an extrapolation (docs/train.md, "Gap to DP")
        mark = "" if r["soc_in_range"] else " (SoC outside the correction range)"
        print(f"| {r['method']} | {r['settings']} | {cell(r['gap_to_dp_pct'], 2)}{mark} | {cell(r['soc_final'], 3)} | "
              f"{cell(r['cost_vs_dp_pct'], 2)} | {r['wall_s']:.0f} | {r['env_steps_per_s']:,.0f} | "
              f"{cell(r['episodes_to_5pct'])} | {cell(r['episodes_to_3pct'])} | {cell(r['wall_s_to_5pct'], 0)} | "
              f"{cell(r['wall_s_to_3pct'], 0)} |")


def verdict(rows: list[dict]) -> list[str]:
    """Where an SB3 run is closer to DP than our best, or reaches 5 % sooner: one line each (a
    final SoC outside the correction's range is an extrapolated gap: said, not compared)."""
    ours = [r for r in rows if r["method"].startswith("ours")]
    best = min((r["gap_to_dp_pct"] for r in ours if r["soc_in_range"]), default=float("inf"))
    fastest = min((r["wall_s_to_5pct"] for r in ours if r["wall_s_to_5pct"] is not None), default=float("inf"))
    out = []
    for r in rows:
        if r["method"].startswith("ours"):
            continue
        if not r["soc_in_range"]:
            out.append(f"{r['method']} ({r['settings']}) ends at SoC {r['soc_final']:.3f}, outside the correction "
                       f"range: its {r['gap_to_dp_pct']:.2f} % is an extrapolation (Eq. 10 cost "
                       f"{r['cost_vs_dp_pct']:+.0f} % vs DP)")
        elif r["gap_to_dp_pct"] < best:
            out.append(f"{r['method']} ({r['settings']}) is closer to DP than our best ({r['gap_to_dp_pct']:.2f} % "
                       f"vs {best:.2f} %)")
        if r["wall_s_to_5pct"] is not None and r["wall_s_to_5pct"] < fastest:
            out.append(f"{r['method']} ({r['settings']}) reaches 5 % sooner ({r['wall_s_to_5pct']:.0f} s)")
    return out or ["ours beat every SB3 run on % of DP and on the wall time to reach 5 %"]


_WORKER: dict = {}


def _worker_init(episodes: int) -> None:
    # each worker process builds the problem once (DP from its disk cache) and trains on one thread
    exit_with_parent()
    os.environ["HEV_NO_PROGRESS"] = "1"
    torch.set_num_threads(1)
    _WORKER["p"] = Problem.build(episodes)


def _run_task(task: tuple[str, str, str, int, int]) -> dict:
    kind, method, settings, episodes, seed = task
    p = _WORKER["p"]
    return run_ours(p, method, episodes, seed) if kind == "ours" else run_peer(p, method, settings, episodes, seed)


def run_tasks(tasks: list[tuple[str, str, str, int, int]], episodes: int, jobs: int) -> list[dict]:
    """The rows of `tasks` in their order: in this process, or `jobs` worker processes at once (one
    run per core, each on one thread: every run's wall time is one core's, as in a serial run).
    A line per finished run, with an ETA from the runs so far."""
    t0 = time.perf_counter()
    rows: list[dict | None] = [None] * len(tasks)

    def report(i: int, row: dict) -> None:
        rows[i] = row
        done = sum(r is not None for r in rows)
        left = (time.perf_counter() - t0) / done * (len(tasks) - done)
        print(f"  run {done}/{len(tasks)}: {row['method']} ({row['settings']}) {row['wall_s']:.0f} s; "
              f"ETA {left / 60:.1f} min", file=sys.stderr, flush=True)

    if jobs <= 1:
        _worker_init(episodes)
        for i, t in enumerate(tasks):
            report(i, _run_task(t))
        return rows
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"), initializer=_worker_init,
                             initargs=(episodes,)) as pool:
        futures = {pool.submit(_run_task, t): i for i, t in enumerate(tasks)}
        for f in as_completed(futures):
            report(futures[f], f.result())
    return rows


def main(json_path: str | None = None, quick: bool = False, episodes: int | None = None, jobs: int = 1) -> dict:
    if sb3 is None:
        print(SB3_MISSING)
        raise SystemExit(2)
    os.environ["HEV_NO_PROGRESS"] = "1"
    torch.set_num_threads(1)
    episodes = episodes or (3 if quick else 30)
    settings = ("seed",) if quick else ("seed", "default")
    command = ("hev bench peers" + (" --quick" if quick else "") + (f" --episodes {episodes}" if episodes not in (3, 30)
               else "") + (f" --jobs {jobs}" if jobs > 1 else "") + (f" --json {json_path}" if json_path else ""))
    print(f"machine: {machine(f'torch {torch.__version__} (1 thread)', version(sb3, 'stable-baselines3'), load=True)}\n"
          f"command: {command}\n"
          f"cycle {CYCLE}, {episodes} episodes each (the same env steps), seed 0, experiment=paper settings"
          f"{f', {jobs} runs at a time (one core each)' if jobs > 1 else ''}\n")
    tasks = [("ours", a, "seed", episodes, 0) for a in OURS]
    tasks += [("sb3", m, s, episodes, 0) for s in settings for m in PEERS]
    t0 = time.perf_counter()
    rows = run_tasks(tasks, episodes, jobs)
    print_table(rows)
    lines = verdict(rows)
    print("\n" + "\n".join(lines))
    result = {"command": command, "cycle": CYCLE, "episodes": episodes, "jobs": jobs, "rows": rows, "verdict": lines,
              "bench_wall_s": time.perf_counter() - t0}
    if json_path:
        write_json_atomic(Path(json_path), result)
    sys.stdout.flush()
    return result


def seed_summary(rows: list[dict]) -> list[dict]:
    """Per method: the seeds' gaps to DP (median and range), and how many end with the SoC inside
    the correction's range (outside it the gap is an extrapolation: those seeds are counted apart)."""
    out = []
    for method in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == method]
        gaps = np.array([r["gap_to_dp_pct"] for r in rs])
        out.append({"method": method, "seeds": [r["seed"] for r in rs], "gap_to_dp_pct": gaps.tolist(),
                    "soc_final": [r["soc_final"] for r in rs], "median_gap_pct": float(np.median(gaps)),
                    "min_gap_pct": float(gaps.min()), "max_gap_pct": float(gaps.max()),
                    "soc_in_range": int(sum(r["soc_in_range"] for r in rs)),
                    "median_cost_vs_dp_pct": float(np.median([r["cost_vs_dp_pct"] for r in rs]))})
    return out


def print_seed_table(summary: list[dict]) -> None:
    print("| method | % of DP per seed (final SoC) | median | range | SoC in range | Eq. 10 cost vs DP % (median) |\n"
          "|---|---|---:|---:|---:|---:|")
    for m in summary:
        per = " / ".join(f"{g:.1f} ({s:.2f})" for g, s in zip(m["gap_to_dp_pct"], m["soc_final"], strict=True))
        print(f"| {m['method']} | {per} | {m['median_gap_pct']:.1f} | {m['min_gap_pct']:.1f}-{m['max_gap_pct']:.1f} | "
              f"{m['soc_in_range']}/{len(m['seeds'])} | {m['median_cost_vs_dp_pct']:.0f} |")


def seeds_main(seeds: list[int], methods: list[str], episodes: int = 30, json_path: str | None = None) -> dict:
    """The seed-settings comparison over several seeds (`python -m hevems_cli.bench.peers --seeds
    0,1,2`): each of `methods` (ours: ddpg / ddpg_expert / dql; SB3: DDPG / TD3 / SAC / DQN) once per seed."""
    if sb3 is None:
        print(SB3_MISSING)
        raise SystemExit(2)
    os.environ["HEV_NO_PROGRESS"] = "1"
    torch.set_num_threads(1)
    print(f"machine: {machine(f'torch {torch.__version__} (1 thread)', version(sb3, 'stable-baselines3'))}\n"
          f"cycle {CYCLE}, {episodes} episodes each, seeds {seeds}, experiment=paper settings\n")
    p = Problem.build(episodes)
    rows = []
    for m in methods:
        for seed in seeds:
            row = run_ours(p, m, episodes, seed) if m in OURS else run_peer(p, m, "seed", episodes, seed)
            rows.append({**row, "seed": seed})
    summary = seed_summary(rows)
    print_seed_table(summary)
    result = {"cycle": CYCLE, "episodes": episodes, "seeds": seeds, "rows": rows, "summary": summary}
    if json_path:
        write_json_atomic(Path(json_path), result)
    return result


if __name__ == "__main__":  # pragma: no cover
    ap = argparse.ArgumentParser(description="hev bench peers; with --seeds: the seed-settings table over seeds")
    ap.add_argument("--json", default=None)
    ap.add_argument("--seeds", default=None, help="comma-separated seeds, e.g. 0,1,2")
    ap.add_argument("--methods", default="ddpg,ddpg_expert,dql,DDPG,DQN")
    ap.add_argument("--episodes", type=int, default=None, help="episodes per run (default 30; 3 with --quick)")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time, one core each")
    a = ap.parse_args()
    if a.seeds is None:
        main(a.json, a.quick, a.episodes, a.jobs)
    else:
        seeds_main([int(x) for x in a.seeds.split(",")], a.methods.split(","), a.episodes or 30, a.json)
