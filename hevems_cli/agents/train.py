"""The training loop behind `hev train`: `train(cfg, out_dir, run) -> summary`.

Per round, `train.num_envs` episodes run at once in the vectorised env (episode e runs training
cycle e mod C). Each env step: the agent acts for every active env, the env projects and applies,
the transitions (applied actions) go to replay, and `agent.updates_per_step` gradient updates per
transition follow once `learning_starts` transitions are stored. After each round: the episodes'
figures (total reward, fuel, final SoC, SoC-corrected fuel, gap to DP, wall time) go to the
learning curve and MLflow (step = episode); every `eval_every` episodes the actor is evaluated
greedily on all training cycles; every `checkpoint_every` episodes a checkpoint holds everything
to resume exactly (networks, targets, optimisers, replay, RNG states, counters, the curve so far).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from omegaconf import OmegaConf
from tqdm import tqdm

from hevems_cli.agents.data import TrainingData, build_training_data
from hevems_cli.agents.ddpg import DDPG
from hevems_cli.agents.dql import DQL
from hevems_cli.agents.policy import Policy, save_policy
from hevems_cli.agents.replay import ReplayBuffer
from hevems_cli.env.core import VecEnv, obs_spec, run_open_loop
from hevems_cli.errors import HevError
from hevems_cli.io import atomic_write, write_parquet_atomic
from hevems_cli.model.api import rollout, trajectory_figures
from hevems_cli.model.equivalence import engine_g_per_soc
from hevems_cli.tracking import resolve_run

AGENTS = {"ddpg": (DDPG, False), "ddpg_expert": (DDPG, True), "dql": (DQL, False)}
CHECKPOINT = "checkpoints/last.pt"
CHECKPOINT_FORMAT = 1
# config keys that may differ between a checkpoint and the run resuming it (they do not change
# what is learned): budgets, logging, output
RESUME_FREE = {"train.episodes", "train.max_wall_s", "train.checkpoint_every", "train.log_every",
               "train.eval_every", "train.plots", "train.threads", "tracking", "resume", "dp.progress",
               "dp.plots", "dp.cache", "dp.cache_dir", "train.catalog_dir"}


class TrainingDivergedError(HevError):
    """A loss became NaN or infinite: training stops (the run is marked FAILED)."""


@dataclass
class LoopState:
    episode: int = 0  # episodes finished
    updates: int = 0
    env_steps: int = 0
    credit: float = 0.0  # gradient updates owed (updates_per_step per stored transition)
    wall_s: float = 0.0  # training time so far, all sessions together
    curve: list = field(default_factory=list)  # one dict per episode
    reached: dict = field(default_factory=dict)  # first episode whose greedy gap is within 5 / 3 %


def make_agent(agent_cfg, obs_dim: int, pe_max_w: float, num_envs: int):
    if agent_cfg.name not in AGENTS:
        raise HevError(f"agent.name: '{agent_cfg.name}' is not one of {', '.join(AGENTS)}")
    cls, guided = AGENTS[agent_cfg.name]
    if agent_cfg.noise not in ("gaussian", "ou"):
        raise HevError(f"agent.noise: '{agent_cfg.noise}' is not one of gaussian, ou")
    for key in ("batch_size", "memory_size"):
        if getattr(agent_cfg, key) < 1:
            raise HevError(f"agent.{key} must be >= 1, got {getattr(agent_cfg, key)}")
    if not 0.0 <= agent_cfg.gamma <= 1.0 or not 0.0 < agent_cfg.tau <= 1.0:
        raise HevError("agent.gamma must lie in [0, 1] and agent.tau in (0, 1]")
    if agent_cfg.updates_per_step < 0:
        raise HevError(f"agent.updates_per_step must be >= 0, got {agent_cfg.updates_per_step}")
    try:
        return cls(agent_cfg, obs_dim, pe_max_w, num_envs, guided)
    except ValueError as exc:
        raise HevError(str(exc)) from exc


def config_dict(cfg) -> dict:
    return OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True)


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _learning_keys(cfg_d: dict) -> dict:
    return {k: v for k, v in _flat(cfg_d).items()
            if not any(k == f or k.startswith(f + ".") for f in RESUME_FREE)}


# ---------------------------------------------------------------- evaluation


def greedy_eval(agent, td: TrainingData, spec, cfg) -> list[dict]:
    """The actor alone, no noise, no expert, on every training cycle at once."""
    c = td.data.n_cycles
    env = VecEnv(td.pt, td.data, spec, cfg.problem, c, cfg.env.reward_scale_g, cfg.env.dead_end_penalty_g)
    obs = env.reset(np.arange(c))
    fuel, reward = np.zeros(c), np.zeros(c)
    dead = np.zeros(c, bool)
    none = np.full(c, np.nan)
    while env.active.any():
        request, _ = agent.act(obs, none, np.zeros(c), None, explore=False)
        obs, r, _, _, f = env.step(request)
        fuel += f
        reward += r
        dead |= env.dead_end
    rows = []
    for i, ref in enumerate(td.refs):
        soc_n = float(env.soc[i])
        rows.append({"cycle": ref.name, "fuel_g": fuel[i], "soc_final": soc_n, "total_reward": reward[i],
                     "fuel_corrected_g": ref.corrected(fuel[i], soc_n), "dp_fuel_g": ref.dp_fuel_g,
                     "dead_end": bool(dead[i]), "soc_in_range": ref.soc_in_range(soc_n, cfg.train.soc_correction_span)})
    return rows


def _totals(rows: list[dict]) -> dict:
    fuel_c = float(sum(r["fuel_corrected_g"] for r in rows))
    dp = float(sum(r["dp_fuel_g"] for r in rows))
    return {"fuel_g": float(sum(r["fuel_g"] for r in rows)), "soc_final": float(rows[0]["soc_final"]),
            "fuel_corrected_g": fuel_c, "dp_fuel_g": dp,
            "gap_to_dp_pct": 100.0 * (fuel_c - dp) / dp if dp > 0 and not any(r["dead_end"] for r in rows)
            else float("nan"),
            "total_reward": float(sum(r["total_reward"] for r in rows)),
            "soc_in_range": float(all(r["soc_in_range"] for r in rows))}


# ---------------------------------------------------------------- checkpoints


def _save_checkpoint(path: Path, agent, buf, rng, state: LoopState, cfg_d: dict, run_id: str | None) -> None:
    ckpt = {"format": CHECKPOINT_FORMAT, "config": cfg_d, "agent": agent.state_dict(), "replay": buf.state_dict(),
            "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(), "loop": asdict(state),
            "mlflow_run_id": run_id}
    atomic_write(path, lambda p: torch.save(ckpt, p))


def checkpoint_path(ref: str) -> Path:
    """The last checkpoint of a train run given by output dir (or checkpoint file) or MLflow run id."""
    p = Path(ref).expanduser()
    if p.is_file():
        return p
    return resolve_run(ref, CHECKPOINT)


def _load_checkpoint(ref: str, cfg_d: dict) -> dict:
    path = checkpoint_path(ref)
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # truncated or foreign file
        raise HevError(f"resume={ref}: unreadable checkpoint {path} ({type(exc).__name__})") from exc
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise HevError(f"resume={ref}: {path} is not a hev train checkpoint")
    old, new = _learning_keys(ckpt["config"]), _learning_keys(cfg_d)
    diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    if diff:
        shown = ", ".join(f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in diff[:4])
        raise HevError(f"resume={ref}: the config differs from the checkpoint's in what is learned ({shown})")
    ckpt["path"] = str(path)
    return ckpt


# ---------------------------------------------------------------- outputs


def _plot_curve(curve: pd.DataFrame, path: Path, title: str) -> Path:
    from hevems_cli.plots import _save, plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ax1.plot(curve["episode"], curve["total_reward"], lw=0.8, color="tab:blue", label="total reward (seed Eq. 10)")
    if "shaped_return" in curve and not np.allclose(curve["shaped_return"], curve["total_reward"]):
        ax1.plot(curve["episode"], curve["shaped_return"], lw=0.8, color="tab:orange",
                 label="return of the training signal (shaped)")
    ax1.set_ylabel("per episode [g of cost]")
    ax1.grid(alpha=0.3)
    ax1.legend(loc="best", fontsize=8)
    ax1.set_title(title)
    ev = curve.dropna(subset=["eval_gap_to_dp_pct"]) if "eval_gap_to_dp_pct" in curve else curve.iloc[:0]
    if len(ev):
        ax2.plot(ev["episode"], ev["eval_gap_to_dp_pct"], lw=1.0, color="tab:red", label="greedy actor")
    ax2.plot(curve["episode"], curve["gap_to_dp_pct"], lw=0.6, color="tab:gray", alpha=0.7, label="training episode")
    for y in (5.0, 3.0):
        ax2.axhline(y, ls="--", lw=0.7, color="k")
    ax2.set_ylabel("gap to DP [%] (SoC-corrected)")
    ax2.set_xlabel("episode")
    ax2.set_yscale("symlog", linthresh=10.0)
    ax2.grid(alpha=0.3)
    ax2.legend(loc="best", fontsize=8)
    return _save(fig, path)


def shaping_g_per_soc(cfg, td: TrainingData) -> np.ndarray:
    """lambda per training cycle of the shaping potential Phi = lambda (SoC - SoC_ref)."""
    e = cfg.env
    if e.shaping == "none":
        return np.zeros(td.data.n_cycles)
    if e.shaping not in ("potential", "ecms"):
        raise HevError(f"env.shaping: '{e.shaping}' is not one of ecms, potential, none")
    if not e.shaping_scale >= 0.0:
        raise HevError(f"env.shaping_scale must be >= 0, got {e.shaping_scale}")
    if e.shaping_value == "engine":
        return e.shaping_scale * np.full(td.data.n_cycles, engine_g_per_soc(td.pt))
    if e.shaping_value == "equivalence":
        return e.shaping_scale * np.array([r.g_per_soc for r in td.refs])
    if e.shaping_value == "dp":
        return e.shaping_scale * np.array([r.g_per_soc_dp() for r in td.refs])
    raise HevError(f"env.shaping_value: '{e.shaping_value}' is not one of engine, dp, equivalence")


def shaped_reward(mode: str, reward, lam, soc, soc_next, done, gamma: float, soc_ref: float):
    """ecms: r + lam (SoC' - SoC), the change of stored charge at its fuel price;
    potential: r + gamma Phi(s') - Phi(s), Phi(s) = lam (SoC - SoC_ref), Phi = 0 once the episode ended."""
    if mode == "ecms":
        return reward + lam * (soc_next - soc)
    phi, phi_next = lam * (soc - soc_ref), np.where(done, 0.0, lam * (soc_next - soc_ref))
    return reward + gamma * phi_next - phi


def _progress_disabled() -> bool:
    return bool(os.environ.get("HEV_NO_PROGRESS"))


# ---------------------------------------------------------------- the loop


def train(cfg, out_dir: Path | None = None, run=None, data: TrainingData | None = None) -> dict:
    """Train `cfg.agent` on the training cycles; returns the summary (see docs/train.md)."""
    t_start = time.perf_counter()
    a, t = cfg.agent, cfg.train
    if t.episodes < 1:
        raise HevError(f"train.episodes must be >= 1, got {t.episodes}")
    if t.checkpoint_every < 1 or t.eval_every < 1 or t.log_every < 1:
        raise HevError("train.checkpoint_every, eval_every and log_every must be >= 1")
    if not 0.0 <= t.soc_initial_spread < 0.3:
        raise HevError(f"train.soc_initial_spread must lie in [0, 0.3), got {t.soc_initial_spread}")
    torch.set_num_threads(max(1, int(t.threads)))
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    guided = a.name == "ddpg_expert"
    td = data if data is not None else build_training_data(cfg, need_expert=guided)
    if guided and td.expert_w is None:
        raise HevError("agent=ddpg_expert needs expert actions (expert=dp or expert=logged)")
    spec = obs_spec(cfg.env, cfg.problem.soc_ref)
    b = max(1, min(int(t.num_envs), int(t.episodes)))
    env = VecEnv(td.pt, td.data, spec, cfg.problem, b, cfg.env.reward_scale_g, cfg.env.dead_end_penalty_g)
    agent = make_agent(a, spec.dim, td.pt.pe_max_w, b)
    expert_w = td.expert_w if guided else None
    lam = shaping_g_per_soc(cfg, td) / cfg.env.reward_scale_g  # reward units per unit SoC

    # expert transitions, preloaded once and kept (ddpg_expert, expert_preload)
    demos = []
    if guided and a.expert_preload:
        for c in range(td.data.n_cycles):
            e = expert_w[td.data.start[c]:td.data.start[c] + td.data.length[c]]
            ep = run_open_loop(td.pt, td.data, spec, cfg.problem, c, agent.expert_request_w(e),
                               cfg.env.reward_scale_g, cfg.env.dead_end_penalty_g)
            ep["reward"] = shaped_reward(cfg.env.shaping, ep["reward"], lam[c], ep["soc"][:-1], ep["soc"][1:], ep["done"], a.gamma,
                                         cfg.problem.soc_ref)
            ep["unit"] = agent.stored_unit(ep["request_w"], ep["applied_w"])
            ep["expert_unit"] = agent.to_unit(agent.expert_request_w(e[: len(ep["unit"])]))
            demos.append(ep)
    buf = ReplayBuffer(spec.dim, a.memory_size, sum(len(d["unit"]) for d in demos), a.prioritized, a.per_alpha,
                       a.per_eps)
    for d in demos:
        buf.preload(d["obs"], d["unit"], d["reward"], d["next_obs"], d["done"], d["expert_unit"])

    cfg_d = config_dict(cfg)
    state = LoopState()
    resumed_from = None
    if cfg.resume:
        ckpt = _load_checkpoint(cfg.resume, cfg_d)
        agent.load_state_dict(ckpt["agent"])
        buf.load_state_dict(ckpt["replay"])
        rng.bit_generator.state = ckpt["rng"]
        torch.set_rng_state(ckpt["torch_rng"])
        state = LoopState(**ckpt["loop"])
        resumed_from = ckpt.get("mlflow_run_id") or ckpt["path"]
        if run is not None:
            run.link_upstream("resumed_from", ckpt.get("mlflow_run_id"))
        print(f"hev train: resuming {ckpt['path']} at episode {state.episode}")
    out_dir = Path(out_dir) if out_dir is not None else None
    run_id = getattr(run, "run_id", None)

    logged = 0  # curve rows already sent to MLflow
    if run is not None:
        run.set_tags({"hev.agent": a.name, "hev.training_cycles": ",".join(td.data.names)})

    def flush():
        nonlocal logged
        if run is None or logged >= len(state.curve):
            return
        block = pd.DataFrame(state.curve[logged:])
        for col in block.columns:
            if col in ("episode", "cycle"):
                continue
            vals = block[col].astype(float).to_numpy()
            run.log_metric_series(f"train/{col}" if not col.startswith("eval_") else f"eval/{col[5:]}", vals,
                                  start_step=int(block["episode"].iloc[0]))
        logged = len(state.curve)

    def checkpoint():
        if out_dir is not None:
            _save_checkpoint(out_dir / CHECKPOINT, agent, buf, rng, state, cfg_d, run_id)

    n_cyc = td.data.n_cycles
    stopped_early = False
    t_session = time.perf_counter()
    wall_at_start = state.wall_s
    bar = tqdm(total=t.episodes, initial=min(state.episode, t.episodes), unit="ep", desc=f"train {a.name}",
               disable=_progress_disabled(), dynamic_ncols=True)
    while state.episode < t.episodes:
        if t.max_wall_s is not None and time.perf_counter() - t_session >= t.max_wall_s:
            stopped_early = True
            break
        n = min(b, t.episodes - state.episode)
        ep_ids = state.episode + np.arange(b)
        progress = ep_ids / t.episodes
        soc_start = np.full(n, float(cfg.problem.soc_initial))
        if t.soc_initial_spread > 0.0:
            soc_start = soc_start + rng.uniform(-t.soc_initial_spread, t.soc_initial_spread, n)
        obs = env.reset(ep_ids[:n] % n_cyc, soc_start)
        agent.reset_noise()
        beta = a.per_beta0 + (1.0 - a.per_beta0) * min(1.0, state.episode / t.episodes)
        reward_sum, shaped_sum, fuel_sum, cost_sum = np.zeros(b), np.zeros(b), np.zeros(b), np.zeros(b)
        from_expert_n, steps_n = np.zeros(b), np.zeros(b)
        dead = np.zeros(b, bool)
        losses: list[dict] = []
        while env.active.any():
            m = env.active.copy()
            idx = env.step_index()
            expert_now = expert_w[idx] if expert_w is not None else np.full(b, np.nan)
            request, from_expert = agent.act(obs, expert_now, progress, rng, explore=True)
            soc_before = env.soc.copy()
            next_obs, r, done, applied, fuel = env.step(request)
            shaped = shaped_reward(cfg.env.shaping, r, lam[env.cyc], soc_before, env.soc, done, a.gamma, cfg.problem.soc_ref)
            stored = agent.stored_unit(request[m], applied[m])
            bc_target = (agent.to_unit(agent.expert_request_w(expert_now[m]))
                         if guided and a.bc_weight > 0 else None)
            buf.add(obs[m], stored, shaped[m], next_obs[m], done[m], bc_target)
            moved = agent.also_requested(request[m], applied[m])
            if moved.any():
                buf.add(obs[m][moved], agent.to_unit(request[m][moved]), shaped[m][moved], next_obs[m][moved],
                        done[m][moved], None if bc_target is None else bc_target[moved])
            reward_sum += r
            shaped_sum += np.where(m, shaped, 0.0)
            fuel_sum += fuel
            cost_sum += env.cost_g
            from_expert_n += from_expert & m
            steps_n += m
            dead |= env.dead_end
            state.env_steps += int(m.sum())
            obs = next_obs
            if len(buf) >= max(a.learning_starts, a.batch_size):
                state.credit += a.updates_per_step * int(m.sum())
                p_now = float(state.episode / t.episodes)
                while state.credit >= 1.0:
                    info = agent.update(buf, rng, beta, p_now)
                    state.credit -= 1.0
                    state.updates += 1
                    bad = [k for k, v in info.items() if not math.isfinite(v)]
                    if bad:
                        raise TrainingDivergedError(
                            f"{a.name}: {bad[0]} is {info[bad[0]]} at episode {state.episode + 1}, update "
                            f"{state.updates}; lower agent.lr_actor / agent.lr_critic or raise env.reward_scale_g")
                    losses.append(info)
        # ---- the round's episodes
        state.wall_s = wall_at_start + time.perf_counter() - t_session
        mean_loss = {k: float(np.mean([x[k] for x in losses])) for k in losses[0]} if losses else {}
        for j in range(n):
            c = int(ep_ids[j] % n_cyc)
            ref = td.refs[c]
            soc_n = float(env.soc[j])
            s0 = float(soc_start[j])
            row = {"episode": int(ep_ids[j] + 1), "cycle": ref.name, "total_reward": float(reward_sum[j]),
                   "shaped_return": float(shaped_sum[j]),
                   "cost_g": float(cost_sum[j]), "fuel_g": float(fuel_sum[j]), "soc_initial": s0, "soc_final": soc_n,
                   "fuel_corrected_g": ref.corrected(fuel_sum[j], soc_n, s0),
                   "gap_to_dp_pct": ref.gap_pct(fuel_sum[j], soc_n, s0) if not dead[j] else float("nan"),
                   "expert_fraction": float(from_expert_n[j] / max(steps_n[j], 1)), "dead_end": float(dead[j]),
                   "wall_s": state.wall_s, "updates": float(state.updates), **mean_loss}
            state.curve.append(row)
        prev = state.episode
        state.episode += n
        bar.update(n)
        if state.episode // t.eval_every > prev // t.eval_every or state.episode >= t.episodes:
            ev = _totals(greedy_eval(agent, td, spec, cfg))
            state.curve[-1].update({f"eval_{k}": v for k, v in ev.items()})
            for pct in (5, 3):
                key = f"{pct}pct"
                if key not in state.reached and ev["gap_to_dp_pct"] <= pct and ev["soc_in_range"]:
                    state.reached[key] = {"episode": state.episode, "wall_s": state.wall_s}
            bar.set_postfix(gap=f"{ev['gap_to_dp_pct']:.2f}%", reward=f"{ev['total_reward']:.1f}")
        if state.episode // t.log_every > prev // t.log_every:
            flush()
        if state.episode // t.checkpoint_every > prev // t.checkpoint_every or state.episode >= t.episodes:
            checkpoint()
    bar.close()
    state.wall_s = wall_at_start + time.perf_counter() - t_session if stopped_early else state.wall_s
    checkpoint()
    flush()
    if stopped_early:
        print(f"hev train: train.max_wall_s={t.max_wall_s:g} reached after {state.episode} of {t.episodes} "
              f"episodes; checkpoint written, continue with resume={out_dir if out_dir else '<dir>'}")
    return _finish(cfg, td, agent, spec, state, out_dir, run, t_start, stopped_early, resumed_from)


def _finish(cfg, td: TrainingData, agent, spec, state: LoopState, out_dir, run, t_start, stopped_early,
            resumed_from) -> dict:
    """The deployed policy, its greedy evaluation through `model.api.rollout`, the outputs."""
    a = cfg.agent
    policy = Policy.from_agent(agent, a.name, list(a.hidden), spec)
    p = cfg.problem
    rows, trajectories = [], {}
    for steps, ref in zip(td.data.steps, td.refs, strict=True):
        traj = rollout(td.pt, steps, policy.controller(steps), p.soc_initial, p.soc_ref, p.delta)
        fig = trajectory_figures(traj, steps.distance_m, cfg.vehicle.fuel_density_kgpl)
        trajectories[ref.name] = traj
        rows.append({"cycle": ref.name, "fuel_g": fig["fuel_g"], "soc_final": fig["soc_final"],
                     "fuel_corrected_g": ref.corrected(fig["fuel_g"], fig["soc_final"]), "dp_fuel_g": ref.dp_fuel_g,
                     "total_reward": -float(traj["cost"].sum()) / cfg.env.reward_scale_g,
                     "dead_end": fig["infeasible_steps"] > 0, "fuel_l_per_100km": fig["fuel_l_per_100km"],
                     "soc_in_range": ref.soc_in_range(fig["soc_final"], cfg.train.soc_correction_span),
                     "infeasible_steps": fig["infeasible_steps"]})
    tot = _totals(rows)
    summary = {
        "agent": a.name, "training_cycles": ",".join(td.data.names), "episodes": state.episode,
        "episodes_planned": cfg.train.episodes, "stopped_early": stopped_early, "updates": state.updates,
        "env_steps": state.env_steps, "train_wall_s": state.wall_s,
        "fuel_g": tot["fuel_g"], "soc_final": tot["soc_final"], "fuel_corrected_g": tot["fuel_corrected_g"],
        "dp_fuel_g": tot["dp_fuel_g"], "gap_to_dp_pct": tot["gap_to_dp_pct"],
        "infeasible_steps": int(sum(r["infeasible_steps"] for r in rows)),
        "soc_correction": cfg.train.soc_correction, "soc_in_correction_range": bool(tot["soc_in_range"]),
    }
    if len(rows) == 1:
        summary["fuel_l_per_100km"] = rows[0]["fuel_l_per_100km"]
    else:
        for r in rows:
            for k in ("fuel_g", "soc_final", "fuel_corrected_g", "dp_fuel_g"):
                summary[f"{r['cycle']}.{k}"] = r[k]
            summary[f"{r['cycle']}.gap_to_dp_pct"] = 100.0 * (r["fuel_corrected_g"] - r["dp_fuel_g"]) / r["dp_fuel_g"]
    for pct in (5, 3):
        hit = state.reached.get(f"{pct}pct")
        summary[f"episodes_to_{pct}pct"] = hit["episode"] if hit else None
        summary[f"wall_s_to_{pct}pct"] = hit["wall_s"] if hit else None
    if resumed_from:
        summary["resumed_from"] = str(resumed_from)
    if out_dir is not None:
        cfg_d = config_dict(cfg)
        pdir = save_policy(out_dir / "policy", agent, a.name, list(a.hidden), spec, cfg_d)
        curve = pd.DataFrame(state.curve)
        atomic_write(out_dir / "learning_curve.csv", lambda q: curve.to_csv(q, index=False))
        files = [out_dir / "learning_curve.csv"]
        for name, traj in trajectories.items():
            files.append(write_parquet_atomic(traj, out_dir / f"trajectory_{name}.parquet",
                                              {"cycle": name, "agent": a.name, "policy": "greedy actor"}))
        if cfg.train.plots and len(curve):
            from hevems_cli.plots import plot_soc

            files.append(_plot_curve(curve, out_dir / "learning_curve.png",
                                     f"{a.name} on {', '.join(td.data.names)} (seed {cfg.seed})"))
            for ref in td.refs:
                series = {a.name: trajectories[ref.name]}
                if ref.dp_trajectory is not None:
                    series["DP"] = ref.dp_trajectory
                files.append(plot_soc(series, out_dir / f"soc_{ref.name}.png", f"SoC on {ref.name}"))
        if run is not None:
            run.log_artifacts(pdir, "policy")
            for f in files:
                run.log_artifact(f, "plots" if f.suffix == ".png" else None)
            run.log_artifact(out_dir / CHECKPOINT, "checkpoints")
    summary["wall_s"] = time.perf_counter() - t_start
    return summary
