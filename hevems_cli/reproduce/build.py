"""The steps of a reproduce profile (`build_plan`): DP, the trainings (our defaults and the seed's
budget, the extra experts, the ablations, the sensitivity variants, multi-trip), the evaluations
that read them, the peer benchmark. Each step's jobs, labels and estimated seconds;
`plan.assign_hashes` links them."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from omegaconf import DictConfig

from hevems_cli.errors import HevError
from hevems_cli.paths import CONF_DIR
from hevems_cli.reproduce.plan import Axis, Step, assign_hashes
from hevems_cli.reproduce.profile import multi_trip_split

SEED = Axis("seed", (), "s", "${seed}")


def _agent_axis(agents) -> Axis:
    return Axis("agent", tuple(agents), "", "${hydra:runtime.choices.agent}")


def _seed_axis(seeds) -> Axis:
    return Axis("seed", tuple(int(s) for s in seeds), "s", "${seed}")


def _launcher(cfg: DictConfig) -> list[str]:
    return [f"hydra/launcher={cfg.launcher}"]


def _train_step(cfg: DictConfig, name: str, out: Path, agents, seeds, overrides, budget_key: str, part: str,
                labels: dict, extra_axis: Axis | None = None) -> Step:
    ep = float(cfg.budgets[budget_key].episodes) if budget_key in cfg.budgets else 0.0
    axes = [_agent_axis(agents), _seed_axis(seeds)] if extra_axis is None else \
        [extra_axis, _agent_axis(agents), _seed_axis(seeds)]
    step = Step(name, "train", [f"cycle={cfg.train_cycle}", *overrides, *cfg.stage_overrides.train, *_launcher(cfg)],
                axes, out / name, part, labels=labels, process_s=cfg.cost.process_s, parallel=cfg.jobs_parallel)
    return step, ep


def _finish_train(cfg, step: Step, episodes: float, cost_key: str, expert_scale: float = 1.0) -> Step:
    """Jobs with their estimate: start-up, episodes x the per-episode cost, and for ddpg_expert with
    the equivalence action (not experiment=paper's power action) the expert's implied actions."""
    step.build_jobs()
    for j in step.jobs:
        agent = j.values["agent"]
        expert = cfg.cost.expert_s * expert_scale if agent == "ddpg_expert" and cost_key != "paper" else 0.0
        j.est_s = cfg.cost.process_s + expert + episodes * float(cfg.cost.episode_s[cost_key].get(agent, 3.0))
        j.labels.update({"agent": agent, "seed": j.values["seed"]})
    return step


def _dp_step(cfg, out: Path) -> Step:
    s = Step("dp", "dp", [*cfg.stage_overrides.dp, *_launcher(cfg)],
             [Axis("cycle", tuple(cfg.dp_cycles), "", "${hydra:runtime.choices.cycle}")], out / "dp", "dp",
             est_default_s=cfg.cost.dp_s, process_s=cfg.cost.process_s, parallel=cfg.jobs_parallel)
    s.build_jobs()
    return s


def _budget_steps(cfg, out: Path) -> list[Step]:
    steps = []
    for key, b in cfg.budgets.items():
        step, ep = _train_step(cfg, f"train_{key}", out, cfg.agents, b.seeds, list(b.overrides), key, "train",
                               {"budget": key, "train_set": cfg.train_cycle})
        steps.append(_finish_train(cfg, step, float(b.episodes), key))
    return steps


def _experts_step(cfg, out: Path) -> Step | None:
    """The agents that learn from an expert (ddpg_expert, bc among `agents`) trained once more with
    each extra expert of `experts` (conf/expert/NAME.yaml), on train_cycle at the demo budget and its
    seeds; each job is labelled with its expert (method AGENT+NAME in every table)."""
    from hevems_cli.configs.train import EXPERT_AGENTS

    experts = [str(e) for e in cfg.get("experts") or []]
    agents = [a for a in cfg.agents if a in {str(x) for x in EXPERT_AGENTS}]
    if not experts or not agents:
        return None
    for e in experts:
        if not (CONF_DIR / "expert" / f"{e}.yaml").exists():
            raise HevError(f"experts: '{e}' has no conf/expert/{e}.yaml")
    b = cfg.budgets.demo
    axis = Axis("expert", tuple(experts), "", "${hydra:runtime.choices.expert}")
    step, _ = _train_step(cfg, "train_experts", out, agents, b.seeds, list(b.overrides), "demo", "train",
                          {"budget": "demo", "train_set": cfg.train_cycle}, axis)
    step = _finish_train(cfg, step, float(b.episodes), "demo")
    for j in step.jobs:
        j.labels["expert"] = j.values["expert"]
    return step


def _variant_step(cfg, out: Path, group: str, agents) -> Step | None:
    """Training of each variant of config group `group` (conf/ablation/, conf/sensitivity/): its
    section of the profile names the variants, the budget and the seeds; each job is labelled."""
    v = cfg.ablations if group == "ablation" else cfg.sensitivity
    if not v.enabled or not v.variants:
        return None
    b = cfg.budgets[v.budget]
    axis = Axis(f"+{group}", tuple(v.variants), "", f"${{hydra:runtime.choices.{group}}}")
    step, _ = _train_step(cfg, f"train_{group}", out, agents, v.seeds, list(b.overrides), v.budget, group,
                          {"budget": v.budget}, axis)
    step = _finish_train(cfg, step, float(b.episodes), v.budget)
    for j in step.jobs:
        j.labels["variant"] = j.values[f"+{group}"]
    return step


def _ablation_step(cfg, out: Path) -> Step | None:
    return _variant_step(cfg, out, "ablation", [cfg.ablations.agent])


def _sensitivity_step(cfg, out: Path) -> Step | None:
    return _variant_step(cfg, out, "sensitivity", cfg.sensitivity.agents)


def _policies(steps: list[Step]) -> list[str]:
    return [str((j.dir / "policy").resolve()) for s in steps for j in s.jobs]


def _eval_step(cfg, name: str, out: Path, part: str, cycle_axis: Axis, base: list[str], sources: list[Step],
               n_policies: int) -> Step:
    from hevems_cli.evaluation.baselines import BASELINES  # lazy: the model (the plan needs no pandas)

    runs = ",".join(_policies(sources))
    step = Step(name, "eval", [*base, f"eval.runs=[{runs}]", "eval.plots=false", *cfg.stage_overrides.eval,
                               *_launcher(cfg)],
                [cycle_axis], out / name, part, upstream=[s.name for s in sources],
                est_default_s=cfg.cost.eval_cycle_s + n_policies * cfg.cost.eval_policy_s,
                process_s=cfg.cost.process_s, parallel=cfg.jobs_parallel,
                # an eval made before a method was added (sdp) runs again
                salt={"methods": list(BASELINES)})
    step.build_jobs()
    return step


def _multi_trip_steps(cfg, out: Path, notes: list[str], cycle1_steps: list[Step]) -> list[Step]:
    m = cfg.multi_trip
    if not m.enabled:
        return []
    split = multi_trip_split(m.split)
    if split is None or not (CONF_DIR / "experiment" / f"{m.experiment}.yaml").exists():
        notes.append(f"multi_trip: skipped (conf/split/{m.split}.yaml or conf/experiment/{m.experiment}.yaml "
                     "does not exist)")
        return []
    train_trips, held = split
    if m.max_heldout and len(held) > m.max_heldout:
        notes.append(f"multi_trip: {m.max_heldout} of the {len(held)} held-out trips evaluated (profile {cfg.name})")
        held = held[: m.max_heldout]
    overrides = [f"experiment={m.experiment}", *m.overrides]
    if m.max_train_trips and len(train_trips) > m.max_train_trips:
        notes.append(f"multi_trip: trained on {m.max_train_trips} of the {len(train_trips)} training trips "
                     f"(profile {cfg.name})")
        train_trips = train_trips[: m.max_train_trips]
        overrides.append(f"train.cycles=[{','.join(train_trips)}]")
    episodes = next((float(o.split("=", 1)[1]) for o in m.overrides if o.startswith("train.episodes=")),
                    float(m.episodes))
    # the first seed alone: it solves DP and the SoC-correction curves of every training trip into
    # dp.cache_dir, which the other seeds then read (in parallel they would each solve them)
    steps = []
    for name, seeds, first in (("train_multitrip", m.seeds[:1], True), ("train_multitrip_more", m.seeds[1:], False)):
        if not seeds:
            continue
        step, _ = _train_step(cfg, name, out, m.agents, seeds, overrides, "demo", "multi_trip",
                              {"budget": m.experiment, "train_set": f"{len(train_trips)} trips"})
        # the expert's implied actions scale with the training trips' steps (cycle1: 1813)
        step = _finish_train(cfg, step, episodes, "multitrip", len(train_trips) * cfg.cost.trip_steps_mean / 1813.0)
        if first:
            step.process_s += len(train_trips) * cfg.cost.trip_cache_s
        steps.append(step)
    trips = Axis("cycle.trip_id", tuple(held), "", "${cycle.trip_id}")
    # the sdp method's driver model: the same split's training trips (its default, named)
    ev = _eval_step(cfg, "eval_multitrip", out, "multi_trip", trips, ["cycle=catalog", f"driver.split={m.split}"],
                    [*steps, *cycle1_steps],
                    sum(len(s.jobs) for s in (*steps, *cycle1_steps)))
    ev.labels["train_trips"] = train_trips
    return [*steps, ev]


def _peers_step(cfg, out: Path, notes: list[str]) -> Step | None:
    p = cfg.peers
    if not p.enabled:
        return None
    if importlib.util.find_spec("stable_baselines3") is None:
        notes.append('peers: skipped: Stable-Baselines3 is not installed (pip install -e ".[peers]")')
        return None
    if p.get("cut"):
        notes.append(str(p.cut))
    d = out / "peers"
    if p.seeds:
        cmd = [sys.executable, "-m", "hevems_cli.bench.peers", "--seeds", str(p.seeds), "--json", str(d / "summary.json")]
    else:
        cmd = ["bench", "peers", "--json", str(d / "summary.json"), *(["--quick"] if p.quick else []),
               *([f"--episodes={p.episodes}"] if p.get("episodes") else []), f"--jobs={p.get('jobs', 1)}"]
    # the cost per 30-episode run, scaled to the episodes, over the runs at a time
    est_s = (cfg.cost.peers_quick_s if p.quick
             else cfg.cost.peers_s * (p.get("episodes") or 30) / 30 / max(1, p.get("jobs", 1)))
    s = Step("peers", "bench peers", [], [], d, "peers", command=cmd, est_default_s=est_s)
    s.build_jobs()
    s.jobs[0].dir = d  # one job: the step's own folder
    return s


def _humanlike_step(cfg, out: Path, notes: list[str]) -> Step | None:
    """`hev experiment humanlike` (issue 26 item 4), one job: the SDP half, and the agent half when
    `humanlike.agent` names one."""
    h = cfg.humanlike
    if not h.enabled:
        notes.append("human-like (own history vs others'): skipped (humanlike.enabled=false; "
                     "`hev experiment humanlike` runs it alone, docs/sdp.md)")
        return None
    d = out / "humanlike"
    agent = [f"agent={h.agent}", f"agent_episodes={int(h.agent_episodes)}"] if h.agent else []
    cmd = ["experiment", "humanlike", "--out", str(d), *agent, *[str(o) for o in h.overrides]]
    est_s = cfg.cost.humanlike_sdp_s + (cfg.cost.humanlike_agent_s if h.agent else 0.0)
    s = Step("humanlike", "experiment humanlike", [], [], d, "humanlike", command=cmd, est_default_s=est_s)
    s.build_jobs()
    s.jobs[0].dir = d  # one job: the step's own folder
    return s


def build_plan(cfg: DictConfig, out: Path) -> tuple[list[Step], list[str]]:
    """The steps of profile `cfg` writing under `out`, and notes on what it leaves out."""
    notes: list[str] = [str(b.cut) for b in cfg.budgets.values() if b.get("cut")]
    steps = [_dp_step(cfg, out), *_budget_steps(cfg, out)]
    experts = _experts_step(cfg, out)
    if experts is not None:
        steps.append(experts)
    main_trains = [s for s in steps if s.part == "train"]
    for extra in (_ablation_step(cfg, out),):
        if extra is not None:
            steps.append(extra)
    cycles = Axis("cycle", tuple(cfg.eval_cycles), "", "${hydra:runtime.choices.cycle}")
    sources = [s for s in steps if s.stage == "train"]
    steps.append(_eval_step(cfg, "eval", out, "eval", cycles, [], sources, sum(len(s.jobs) for s in sources)))
    sens = _sensitivity_step(cfg, out)
    if sens is not None:
        variants = Axis("+sensitivity", tuple(cfg.sensitivity.variants), "", "${hydra:runtime.choices.sensitivity}")
        nominal = [s for s in main_trains if s.name == f"train_{cfg.sensitivity.budget}"]
        ev = _eval_step(cfg, "eval_sensitivity", out, "sensitivity", variants,
                        [f"cycle={cfg.sensitivity.eval_cycle}"], [sens, *nominal],
                        len(sens.jobs) + sum(len(s.jobs) for s in nominal))
        steps += [sens, ev]
    cycle1 = [s for s in main_trains if s.name in ("train_demo", "train_experts")]
    steps += _multi_trip_steps(cfg, out, notes, cycle1)
    steps += [s for s in (_humanlike_step(cfg, out, notes), _peers_step(cfg, out, notes)) if s is not None]
    assign_hashes(steps)
    return steps, notes
