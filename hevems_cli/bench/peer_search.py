"""`hev bench peers --search N`: ours and Stable-Baselines3's DDPG / TD3, each tuned by the same
Optuna search (the optional extras `.[peers]` and `.[search]`), so the peer table compares tuned
against tuned.

The search is rl-zoo's (rl_zoo3/hyperparams_opt.py, `sample_ddpg_params` / `sample_td3_params`):
TPE from seed 0 after `startup` random trials, the same ranges (discount, learning rate, batch,
replay size, Polyak tau, update interval, action noise: Ornstein-Uhlenbeck, Gaussian or none, with
its std, and the network: small 64x64, medium 256x256, big 400x300), except the batch: up to 256
where rl-zoo goes on to 2048 (`BATCHES`: on one CPU core those trials take over an hour). Ours get the same ranges on
their own keys (`ours_overrides`); where a key has no SB3 counterpart the nearest one is searched:
our agents update every step at a ratio (`agent.updates_per_step`) instead of SB3's bursts of
`train_freq` steps, and our noise decays to a quarter of its start (the default's 0.2 -> 0.05).

Every trial is one run of `bench.peers` (`run_ours` / `run_peer`): UDDS, the seed's settings
(`experiment=paper`) under the sampled ones, `episodes` episodes, seed 0; its objective is the
greedy policy's seed Eq. 10 cost against DP's (`cost_vs_dp_pct`, minimised): it charges the SoC
below SoC_ref, so draining the battery does not pay, which % of DP alone would not see. Each method
also runs once with the seed's settings at the same budget: the row a search has to beat.

A method's study lives in `DIR/optuna_<method>.db` (SQLite), named by the method, budget and
seed: the same command again continues it up to N finished trials. Methods run in `jobs` worker
processes at once (one core and one thread each), a line per finished trial with an ETA.
"""

from __future__ import annotations

import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from hevems_cli.bench import peers
from hevems_cli.bench.harness import exit_with_parent, machine, version
from hevems_cli.io import write_json_atomic

METHODS = ("ours ddpg", "ours ddpg_expert", "SB3 DDPG", "SB3 TD3")
GAMMAS = [0.9, 0.95, 0.98, 0.99, 0.995, 0.999, 0.9999]
# rl-zoo's batches go on to 512, 1024 and 2048: at one gradient step per env step on one CPU core a
# 2048 x (400x300) trial of 8 UDDS episodes takes over an hour, so both sides stop at 256
BATCHES = [16, 32, 64, 100, 128, 256]
BUFFERS = [10_000, 100_000, 1_000_000]
TAUS = [0.001, 0.005, 0.01, 0.02, 0.05, 0.08]
TRAIN_FREQS = [1, 4, 8, 16, 32, 64, 128, 256, 512]
NETS = {"small": [64, 64], "medium": [256, 256], "big": [400, 300]}
UPDATE_RATIOS = [0.125, 0.25, 0.5, 1.0]  # ours: gradient updates per env step
OPTUNA_MISSING = 'hev bench peers --search: needs the optional extra: pip install "hevems[search]"'


def sample_common(trial) -> dict:
    """rl-zoo's DDPG/TD3 ranges that both sides share (names as rl-zoo's)."""
    return {"gamma": trial.suggest_categorical("gamma", GAMMAS),
            "learning_rate": trial.suggest_float("learning_rate", 1e-5, 1.0, log=True),
            "batch_size": trial.suggest_categorical("batch_size", BATCHES),
            "buffer_size": trial.suggest_categorical("buffer_size", BUFFERS),
            "tau": trial.suggest_categorical("tau", TAUS),
            "noise_type": trial.suggest_categorical("noise_type", ["ornstein-uhlenbeck", "normal", None]),
            "noise_std": trial.suggest_float("noise_std", 0.0, 1.0),
            "net_arch": trial.suggest_categorical("net_arch", list(NETS))}


def sb3_kwargs(params: dict) -> dict:
    """SB3 DDPG/TD3 keyword arguments for a trial's parameters (`train_freq` steps, then as many
    gradient steps, as rl-zoo)."""
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    kw = {k: params[k] for k in ("gamma", "learning_rate", "batch_size", "buffer_size", "tau")}
    kw.update(train_freq=params["train_freq"], gradient_steps=params["train_freq"],
              policy_kwargs={"net_arch": NETS[params["net_arch"]]})
    noise = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}.get(params["noise_type"])
    if noise is not None:
        kw["action_noise"] = noise(mean=np.zeros(1), sigma=params["noise_std"] * np.ones(1))
    return kw


def ours_overrides(params: dict) -> tuple[str, ...]:
    """Our Hydra overrides for a trial's parameters (one learning rate for actor and critic, as SB3's)."""
    std = 0.0 if params["noise_type"] is None else params["noise_std"]
    noise = "ou" if params["noise_type"] == "ornstein-uhlenbeck" else "gaussian"
    hidden = ",".join(str(n) for n in NETS[params["net_arch"]])
    return (f"agent.gamma={params['gamma']}", f"agent.lr_actor={params['learning_rate']}",
            f"agent.lr_critic={params['learning_rate']}", f"agent.batch_size={params['batch_size']}",
            f"agent.memory_size={params['buffer_size']}", f"agent.tau={params['tau']}",
            f"agent.updates_per_step={params['updates_per_step']}", f"agent.noise={noise}",
            f"agent.noise_std={std}", f"agent.noise_std_final={std / 4}", f"agent.hidden=[{hidden}]")


def sample(trial, method: str) -> dict:
    params = sample_common(trial)
    if method.startswith("ours"):
        params["updates_per_step"] = trial.suggest_categorical("updates_per_step", UPDATE_RATIOS)
    else:
        params["train_freq"] = trial.suggest_categorical("train_freq", TRAIN_FREQS)
    return params


def run_method(p: peers.Problem, method: str, episodes: int, params: dict | None) -> dict:
    """One run of `method` (None: the seed's settings) at the bench's budget: a `bench.peers` row."""
    kind, name = method.split(" ", 1)
    if kind == "ours":
        return peers.run_ours(p, name, episodes, 0, ours_overrides(params) if params else ())
    return peers.run_peer(p, name, "seed", episodes, 0, sb3_kwargs(params) if params else None)


def study_name(method: str, episodes: int) -> str:
    return f"peers-{method.replace(' ', '_')}-udds-e{episodes}-seed0"


def search(p: peers.Problem, method: str, trials: int, episodes: int, startup: int, out_dir: Path) -> dict:
    """The seed-settings row and the study of `method` continued to `trials` finished trials (a
    study already past `trials` runs nothing and reports all of its trials)."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    db = out_dir / f"optuna_{method.replace(' ', '_')}.db"
    storage = f"sqlite:///{db.resolve()}"
    study = optuna.create_study(study_name=study_name(method, episodes), storage=storage, direction="minimize",
                                sampler=optuna.samplers.TPESampler(seed=0, n_startup_trials=startup),
                                load_if_exists=True)
    # the seed-settings row is run once per study (a resumed search does not pay it again)
    base = study.user_attrs.get("seed_row") or run_method(p, method, episodes, None)
    study.set_user_attr("seed_row", base)
    t0, done0 = time.perf_counter(), _finished(study)

    def objective(trial) -> float:
        params = sample(trial, method)
        row = run_method(p, method, episodes, params)
        trial.set_user_attr("row", row)
        if not math.isfinite(row["cost_vs_dp_pct"]):
            raise ValueError(f"{method}: trial {trial.number} ended with a non-finite cost")
        return float(row["cost_vs_dp_pct"])

    def progress(st, trial) -> None:
        done = _finished(st)
        left = (time.perf_counter() - t0) / max(done - done0, 1) * (trials - done)
        value = "failed" if trial.value is None else f"{trial.value:.1f} %"
        print(f"  {method}: trial {done}/{trials}: Eq. 10 cost vs DP {value}; ETA {left / 60:.1f} min",
              file=sys.stderr, flush=True)

    left = trials - _finished(study)
    if left > 0:
        study.optimize(objective, n_trials=left, catch=(Exception,), callbacks=[progress])
    complete = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    best = min(complete, key=lambda t: t.value) if complete else None
    return {"method": method, "seed_row": base, "trials": len(study.trials), "completed": len(complete),
            "best_row": best.user_attrs["row"] if best else None, "best_params": best.params if best else None,
            "values": [t.value for t in complete], "storage": storage, "study": study.study_name}


def _finished(study) -> int:
    import optuna

    return sum(t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.FAIL) for t in study.trials)


_WORKER: dict = {}


def _worker_init(episodes: int) -> None:
    exit_with_parent()
    os.environ["HEV_NO_PROGRESS"] = "1"
    torch.set_num_threads(1)
    _WORKER["p"] = peers.Problem.build(episodes)


def _run_search(task: tuple) -> dict:
    method, trials, episodes, startup, out_dir = task
    return search(_WORKER["p"], method, trials, episodes, startup, Path(out_dir))


def print_table(results: list[dict], trials: int) -> None:
    print("| method | settings | gap to DP % | final SoC | Eq. 10 cost vs DP % | wall s | tuned parameters |\n"
          "|---|---|---:|---:|---:|---:|---|")
    for r in results:
        for label, row, params in (("seed's", r["seed_row"], None),
                                   (f"tuned (best of {r['completed']}/{trials})", r["best_row"], r["best_params"])):
            if row is None:
                print(f"| {r['method']} | {label} | - | - | - | - | no trial completed |")
                continue
            mark = "" if row["soc_in_range"] else " (SoC outside the correction range)"
            shown = ", ".join(f"{k}={_fmt(v)}" for k, v in params.items()) if params else ""
            print(f"| {r['method']} | {label} | {row['gap_to_dp_pct']:.2f}{mark} | {row['soc_final']:.3f} | "
                  f"{row['cost_vs_dp_pct']:.2f} | {row['wall_s']:.0f} | {shown} |")


def _fmt(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def verdict(results: list[dict]) -> str:
    """Our best tuned run against SB3's best tuned run on the objective."""
    def best(prefix):
        rows = [r["best_row"] for r in results if r["method"].startswith(prefix) and r["best_row"]]
        return min(rows, key=lambda row: row["cost_vs_dp_pct"]) if rows else None

    ours, theirs = best("ours"), best("SB3")
    if ours is None or theirs is None:
        return "no comparison: a side has no completed trial"
    who = "ours" if ours["cost_vs_dp_pct"] < theirs["cost_vs_dp_pct"] else "SB3"
    return (f"tuned against tuned: {who} lower ({ours['method']} {ours['cost_vs_dp_pct']:+.1f} % vs "
            f"{theirs['method']} {theirs['cost_vs_dp_pct']:+.1f} % Eq. 10 cost against DP)")


def main(trials: int, episodes: int = 6, jobs: int = 1, json_path: str | None = None, startup: int | None = None,
         out_dir: str = "outputs/bench_peers_search", methods: tuple[str, ...] = METHODS) -> dict:
    try:
        import optuna
    except ImportError:
        print(OPTUNA_MISSING)
        raise SystemExit(2) from None
    if peers.sb3 is None:
        print(peers.SB3_MISSING)
        raise SystemExit(2)
    os.environ["HEV_NO_PROGRESS"] = "1"
    torch.set_num_threads(1)
    startup = min(trials, 5) if startup is None else startup
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    command = (f"hev bench peers --search {trials} --episodes {episodes}" + (f" --jobs {jobs}" if jobs > 1 else "")
               + (f" --json {json_path}" if json_path else ""))
    where = machine(f"torch {torch.__version__} (1 thread)", version(peers.sb3, "stable-baselines3"),
                    version(optuna), load=True)
    print(f"machine: {where}\n"
          f"command: {command}\n"
          f"cycle {peers.CYCLE}, {episodes} episodes a run, seed 0, experiment=paper settings under the sampled ones; "
          f"{trials} trials a method (TPE seed 0, {startup} random first), objective Eq. 10 cost vs DP (min)\n",
          flush=True)
    tasks = [(m, trials, episodes, startup, out_dir) for m in methods]
    t0 = time.perf_counter()
    results = _run_all(tasks, episodes, jobs)
    print_table(results, trials)
    line = verdict(results)
    print("\n" + line)
    out = {"command": command, "cycle": peers.CYCLE, "episodes": episodes, "trials": trials, "startup": startup,
           "results": results, "verdict": line, "bench_wall_s": time.perf_counter() - t0}
    if json_path:
        write_json_atomic(Path(json_path), out)
    return out


def _run_all(tasks: list[tuple], episodes: int, jobs: int) -> list[dict]:
    if jobs <= 1:
        _worker_init(episodes)
        return [_run_search(t) for t in tasks]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"), initializer=_worker_init,
                             initargs=(episodes,)) as pool:
        return list(pool.map(_run_search, tasks))
