"""`hev experiment reproduce`: the plan, its resume logic (a finished job with the same arguments is
skipped, a changed one is not), results.json's contract from a fake run folder, bad profiles."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest

from hevems_cli.errors import HevError
from hevems_cli.reproduce import plan as reproduce_plan
from hevems_cli.reproduce.build import build_plan
from hevems_cli.reproduce.collect import collect
from hevems_cli.reproduce.profile import load_profile
from hevems_pipelines import reproduce as reproduce_stage

# a small profile: no multi-trip (its split may be absent), no peers
SMALL = ["multi_trip.enabled=false", "peers.enabled=false", "sensitivity.enabled=false"]


def _plan(tmp_path, extra=()):
    cfg = load_profile("quick", [*SMALL, *extra])
    return build_plan(cfg, tmp_path / "out")[0]


def _finish(job: reproduce_plan.Job, step: reproduce_plan.Step, summary: dict | None = None) -> None:
    job.dir.mkdir(parents=True, exist_ok=True)
    (job.dir / "summary.json").write_text(json.dumps(summary or {}))
    reproduce_plan.mark_done(job, step, 1.0)


def test_plan_has_one_job_per_agent_and_seed_of_each_budget(tmp_path):
    cfg = load_profile("quick", [*SMALL, "seeds=[0,1]", "budgets.demo.seeds=[0,1]"])
    steps = {s.name: s for s in build_plan(cfg, tmp_path)[0]}
    assert list(steps) == ["dp", "train_demo", "train_paper", "train_ablation", "eval"]
    names = {j.name for j in steps["train_demo"].jobs}
    assert names == {f"{a}_s{s}" for a in ("ddpg_expert", "ddpg", "dql") for s in (0, 1)}
    assert len(steps["train_ablation"].jobs) == 4 and {j.labels["variant"] for j in steps["train_ablation"].jobs} == \
        {"no_eps", "no_noise", "no_preload", "no_bc"}
    # the eval reads every trained policy, by path
    runs = next(a for a in steps["eval"].args if a.startswith("eval.runs="))
    n_policies = sum(len(steps[s].jobs) for s in ("train_demo", "train_paper", "train_ablation"))
    assert runs.count("/policy") == n_policies
    assert len({j.hash for s in steps.values() for j in s.jobs}) == sum(len(s.jobs) for s in steps.values())


def test_a_finished_job_is_skipped_and_a_changed_config_is_not(tmp_path):
    steps = {s.name: s for s in _plan(tmp_path)}
    demo = steps["train_demo"]
    job = demo.jobs[0]
    assert job in reproduce_plan.pending(demo)
    _finish(job, demo)
    assert job not in reproduce_plan.pending(demo) and len(reproduce_plan.pending(demo)) == len(demo.jobs) - 1
    # the same profile built again: same hashes, still skipped
    again = {s.name: s for s in _plan(tmp_path)}
    assert len(reproduce_plan.pending(again["train_demo"])) == len(demo.jobs) - 1
    # a changed budget: the job and every evaluation downstream of it run again
    changed = {s.name: s for s in _plan(tmp_path, ["budgets.demo.overrides=[experiment=demo,train.episodes=9]"])}
    assert len(reproduce_plan.pending(changed["train_demo"])) == len(demo.jobs)
    assert changed["eval"].jobs[0].hash != steps["eval"].jobs[0].hash
    assert changed["dp"].jobs[0].hash == steps["dp"].jobs[0].hash
    # summary.json without step.json (killed before it was recorded) is not finished
    (demo.jobs[1].dir).mkdir(parents=True)
    (demo.jobs[1].dir / "summary.json").write_text("{}")
    assert demo.jobs[1] in reproduce_plan.pending(demo)


def test_resume_groups_rerun_exactly_the_pending_jobs(tmp_path):
    cfg = load_profile("quick", [*SMALL, "budgets.demo.seeds=[0,1,2]"])
    demo = next(s for s in build_plan(cfg, tmp_path)[0] if s.name == "train_demo")
    done = {("ddpg", 1), ("dql", 0), ("dql", 1), ("dql", 2)}
    for j in demo.jobs:
        if (j.values["agent"], j.values["seed"]) in done:
            _finish(j, demo)
    todo = reproduce_plan.pending(demo)
    covered = []
    for group in reproduce_plan.sweep_groups(demo, todo):
        args = reproduce_plan.sweep_args(demo, group)
        ax = {a.split("=", 1)[0]: a.split("=", 1)[1].split(",") for a in args if a.startswith(("agent=", "seed="))}
        covered += [(a, int(s)) for a, s in itertools.product(ax["agent"], ax["seed"])]
    assert sorted(covered) == sorted((j.values["agent"], j.values["seed"]) for j in todo)
    assert not set(covered) & done


def test_sweep_subdir_names_the_job_folder(tmp_path):
    demo = next(s for s in _plan(tmp_path) if s.name == "train_demo")
    args = reproduce_plan.sweep_args(demo, demo.jobs)
    assert args[:2] == ["train", "-m"]
    assert f"hydra.sweep.dir={demo.dir}" in args
    sub = next(a for a in args if a.startswith("hydra.sweep.subdir="))
    assert sub == "hydra.sweep.subdir=${hydra:runtime.choices.agent}_s${seed}"
    assert {j.name for j in demo.jobs} == {f"{a}_s0" for a in ("ddpg_expert", "ddpg", "dql")}


def _method(kind: str, pct: float, cost: float, policy: str | None = None, soc: float = 0.6) -> dict:
    m = {"kind": kind, "pct_of_dp": pct, "soc_final": soc, "cost_total": cost, "fuel_l_per_100km": 3.0,
         "fuel_corrected_l_per_100km": 3.1, "train_wall_s": 10.0 if policy else None}
    if policy:
        m["policy"] = policy
    return m


def test_results_json_contract_from_a_fake_run(tmp_path):
    steps = _plan(tmp_path, ["budgets.demo.seeds=[0,1]"])
    by = {s.name: s for s in steps}
    for s in steps:
        if s.stage == "train":
            for j in s.jobs:
                _finish(j, s, {"train_wall_s": 10.0, "episodes": 8})
    for j in by["eval"].jobs:
        methods = {"dp": _method("dp", 100.0, 400.0), "rule": _method("rule", 80.0, 500.0),
                   "ecms": _method("ecms", 95.0, 420.0)}
        for s in ("train_demo", "train_paper", "train_ablation"):
            for tj in by[s].jobs:
                pct = 90.0 + tj.values["seed"]  # seeds 0 and 1: mean 90.5, spread [90, 91]
                methods[f"{tj.name}-{s}"] = _method("policy", pct, 440.0, str(tj.dir / "policy"))
        _finish(j, by["eval"], {"cycle": j.values["cycle"], "methods": methods})
    res, rows = collect(steps, tmp_path / "out")
    m = res["methods"]
    assert {"dp", "rule", "ecms", "ddpg_expert", "ddpg", "dql", "ddpg_expert@paper"} <= set(m)
    for name, v in m.items():
        assert {"pct_of_dp", "soc_final", "cost_total", "train_wall_s"} <= set(v), name
    assert m["ddpg_expert"]["n_seeds"] == 2 and m["ddpg_expert"]["pct_of_dp"] == pytest.approx(90.5)
    assert m["ddpg_expert"]["spread"]["pct_of_dp"] == [90.0, 91.0]
    assert m["ddpg_expert"]["cost_vs_dp_pct"] == pytest.approx(10.0)  # 440 / 400 - 1
    assert m["dp"]["cost_vs_dp_pct"] == pytest.approx(0.0)
    assert res["table3_cycle"] == "cycle2" and set(res["cycles"]) == {"cycle2", "udds"}
    assert "skipped" in res["peers"] and "multi_trip" in res
    assert set(res["ablations"]) == {"full", "no_eps", "no_noise", "no_preload", "no_bc"}
    json.dumps(res)  # serialisable as it stands


def test_unknown_profile_or_key_is_one_line(tmp_path, capsys):
    with pytest.raises(HevError, match=r"profile 'nope': no conf/reproduce/nope.yaml \(options: full, quick\)"):
        load_profile("nope")
    with pytest.raises(HevError, match="profile 'quick'.*no_such_key"):
        load_profile("quick", ["no_such_key=1"])
    assert reproduce_stage.main(["--profile", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0] and "full, quick" in err[0]


def test_plan_only_prints_the_estimate_and_runs_nothing(tmp_path, capsys):
    assert reproduce_stage.main(["--quick", "--plan-only", "--out", str(tmp_path / "o"), *SMALL]) == 0
    out = capsys.readouterr().out
    assert "estimated total:" in out and "train_demo" in out
    assert not (tmp_path / "o" / "train_demo").exists()
    assert Path(tmp_path / "o" / "reproduce.log").read_text().count("estimated total:") == 1


def test_multi_trip_compares_each_held_out_trip_by_training_set(tmp_path):
    cfg = load_profile("quick", ["peers.enabled=false", "sensitivity.enabled=false", "multi_trip.max_heldout=3"])
    steps, _ = build_plan(cfg, tmp_path / "out")
    by = {s.name: s for s in steps}
    if "eval_multitrip" not in by:
        pytest.skip("no multi-trip split in conf/split/")
    for s in steps:
        if s.stage == "train":
            for j in s.jobs:
                _finish(j, s, {"train_wall_s": 10.0})
    ev = by["eval_multitrip"]
    multi = by["train_multitrip"].jobs[0]
    cycle1 = next(j for j in by["train_demo"].jobs if j.values["agent"] == multi.values["agent"])
    for i, j in enumerate(ev.jobs):  # multi-trip better on every trip but the last
        m_pct = 95.0 if i < len(ev.jobs) - 1 else 80.0
        _finish(j, ev, {"cycle": j.values["cycle.trip_id"], "methods": {
            "dp": _method("dp", 100.0, 400.0),
            "a": _method("policy", m_pct, 420.0, str(multi.dir / "policy")),
            "b": _method("policy", 90.0, 430.0, str(cycle1.dir / "policy"), soc=0.55)}})
    res, _ = collect(steps, tmp_path / "out")
    mt = res["multi_trip"]
    agent = multi.values["agent"]
    assert len(ev.jobs) == 3 and set(mt["per_trip"]) == {j.values["cycle.trip_id"] for j in ev.jobs}
    assert mt["multi_trip_vs_cycle1"][agent] == {"trips_multi_trip_better": len(ev.jobs) - 1, "trips": len(ev.jobs),
                                                 "median_difference_pct_points": 5.0}
    s = mt["summary"][f"{agent}|cycle1"]
    assert s["pct_of_dp_median"] == 90.0 and s["soc_final_min"] == 0.55
    assert mt["summary"][f"{agent}|multi-trip"]["pct_of_dp_min"] == 80.0


@pytest.mark.parametrize("profile", ["full", "quick"])
def test_every_cycle_a_profile_evaluates_is_feasible_for_its_vehicles(profile):
    # an eval job stops on a cycle the powertrain cannot follow (InfeasibleCycleError): the full
    # profile once listed US06, which the Prius misses at 4 steps, and failed after 27 minutes
    from hevems_cli.configs import compose_typed
    from hevems_cli.cycles import resolve_cycle
    from hevems_cli.model.api import prepare_steps
    from hevems_cli.model.build import build_powertrain

    cfg = load_profile(profile, [])
    variants = [[]] + ([[f"+sensitivity={v}"] for v in cfg.sensitivity.variants] if cfg.sensitivity.enabled else [])
    for extra in variants:
        pt = build_powertrain(compose_typed("eval", ["cycle=cycle2", *extra]).vehicle)
        cycles = [*cfg.eval_cycles, cfg.train_cycle] + ([cfg.sensitivity.eval_cycle] if extra else [])
        for name in cycles:
            assert prepare_steps(pt, resolve_cycle(name), trace_miss=True).trace_misses == 0, (extra, name)


def test_results_page_figures_are_copied_beside_it_and_stale_ones_removed(tmp_path):
    from hevems_cli.reproduce.report import _copy_figures

    run = tmp_path / "out" / "figures"
    run.mkdir(parents=True)
    figs = []
    for name in ("fig4_5_soc_udds.png", "fig7_8_rewards.png"):
        (run / name).write_bytes(name.encode())
        figs.append(run / name)
    dest = tmp_path / "docs" / "figures" / "results"
    dest.mkdir(parents=True)
    (dest / "fig_old.png").write_bytes(b"old")
    copied = _copy_figures(figs, dest)
    assert sorted(p.name for p in dest.iterdir()) == ["fig4_5_soc_udds.png", "fig7_8_rewards.png"]
    assert [p.read_bytes() for p in copied] == [b"fig4_5_soc_udds.png", b"fig7_8_rewards.png"]


def test_each_job_records_the_commit_it_ran_at_and_the_page_says_which(tmp_path):
    from hevems_cli.reproduce.report import _jobs_ran_at

    steps = _plan(tmp_path)
    dp = steps[0]
    reproduce_plan.mark_done(dp.jobs[0], dp, 1.0, "abc1234")
    _finish(dp.jobs[1], dp)  # a job recorded without a commit (before this was recorded)
    assert reproduce_plan.job_commits(steps) == {"abc1234": 1, "": 1}
    assert _jobs_ran_at(reproduce_plan.job_commits(steps)) == " Jobs ran at commit abc1234 (1 job); 1 job(s) before their commit was recorded."
    assert _jobs_ran_at({}) == ""


def test_a_job_finished_with_another_conf_is_named_when_skipped(tmp_path):
    """The hash covers arguments, not the YAML they compose: a conf/ edit must not pass unnoticed."""
    conf = tmp_path / "conf"
    (conf / "experiment").mkdir(parents=True)
    (conf / "experiment" / "paper.yaml").write_text("agent:\n  gamma: 0.95\n")
    before = reproduce_plan.conf_digest(conf)
    assert reproduce_plan.conf_digest(conf) == before
    (conf / "experiment" / "paper.yaml").write_text("agent:\n  gamma: 0.99\n")
    after = reproduce_plan.conf_digest(conf)
    assert after != before
    steps = _plan(tmp_path)
    dp = steps[0]
    _finish(dp.jobs[0], dp)
    reproduce_plan.mark_done(dp.jobs[0], dp, 1.0, "abc1234", before)
    _finish(dp.jobs[1], dp)  # recorded without a digest: not counted
    assert reproduce_plan.is_done(dp.jobs[0])  # still skipped: same arguments
    assert reproduce_plan.ran_with_other_conf(dp, after) == [dp.jobs[0].name]
    assert reproduce_plan.ran_with_other_conf(dp, before) == []


def test_extra_experts_train_the_expert_agents_once_more_and_are_methods_of_every_table(tmp_path):
    """experts=[NAME]: ddpg_expert (the only expert agent of `agents` here) trained with expert=NAME
    at the demo budget; read by the eval; AGENT+NAME in Table 3, not in the ablations' reference."""
    steps = _plan(tmp_path, ["experts=[logged]", "budgets.demo.seeds=[0,1]"])
    by = {s.name: s for s in steps}
    ex = by["train_experts"]
    assert [s.name for s in steps].index("train_experts") < [s.name for s in steps].index("eval")
    assert {j.name for j in ex.jobs} == {"logged_ddpg_expert_s0", "logged_ddpg_expert_s1"}
    assert all(j.labels["expert"] == "logged" and j.labels["budget"] == "demo" for j in ex.jobs)
    args = reproduce_plan.sweep_args(ex, ex.jobs)
    assert "expert=logged" in args and "agent=ddpg_expert" in args and "experiment=demo" in args
    assert "hydra.sweep.subdir=${hydra:runtime.choices.expert}_${hydra:runtime.choices.agent}_s${seed}" in args
    runs = next(a for a in by["eval"].args if a.startswith("eval.runs="))
    assert all(str((j.dir / "policy").resolve()) in runs for j in ex.jobs)
    for s in steps:
        if s.stage == "train":
            for j in s.jobs:
                _finish(j, s, {"train_wall_s": 10.0, "episodes": 8})
    for j in by["eval"].jobs:
        methods = {"dp": _method("dp", 100.0, 400.0)}
        for s in ("train_demo", "train_experts", "train_ablation"):
            for tj in by[s].jobs:
                methods[f"{s}-{tj.name}"] = _method("policy", 80.0 if s == "train_experts" else 90.0, 440.0,
                                                    str(tj.dir / "policy"))
        _finish(j, by["eval"], {"cycle": j.values["cycle"], "methods": methods})
    res, _ = collect(steps, tmp_path / "out")
    assert res["methods"]["ddpg_expert+logged"]["pct_of_dp"] == 80.0
    assert res["methods"]["ddpg_expert"]["pct_of_dp"] == 90.0 and res["ablations"]["full"]["pct_of_dp"] == 90.0
    with pytest.raises(HevError, match="experts: 'nope' has no conf/expert/" "nope[.]yaml"):
        _plan(tmp_path, ["experts=[nope]"])
    assert "train_experts" not in {s.name for s in _plan(tmp_path)}  # experts=[]: the plan as before


def test_eval_jobs_hash_the_methods_they_run(tmp_path):
    """An eval made before a method joined the registry (sdp) is not skipped: the eval steps' hash
    holds the baselines' names; the other steps' hashes do not change."""
    from hevems_cli.evaluation.baselines import BASELINES

    steps = _plan(tmp_path)
    ev = next(s for s in steps if s.name == "eval")
    assert ev.salt == {"methods": list(BASELINES)} and "sdp" in ev.salt["methods"]
    before = {s.name: [j.hash for j in s.jobs] for s in steps}
    ev.salt = {"methods": ["dp", "rule", "ecms"]}
    reproduce_plan.assign_hashes(steps)
    assert [j.hash for j in ev.jobs] != before["eval"]
    assert all([j.hash for j in s.jobs] == before[s.name] for s in steps if s.stage != "eval")


def test_causal_controllers_judged_over_trips_by_hand(tmp_path):
    """Shares of runs within +-0.02 of SoC_0 and within 1.05x DP's cost, median and worst trip;
    a baseline counts once per trip, an agent once per seed."""
    from hevems_cli.reproduce.report import over_trips_md

    cfg = load_profile("quick", ["peers.enabled=false", "sensitivity.enabled=false", "multi_trip.max_heldout=3",
                                 "budgets.demo.seeds=[0,1]"])
    steps, _ = build_plan(cfg, tmp_path / "out")
    by = {s.name: s for s in steps}
    if "eval_multitrip" not in by:
        pytest.skip("no multi-trip split in conf/split/")
    for s in steps:
        if s.stage == "train":
            for j in s.jobs:
                _finish(j, s, {"train_wall_s": 10.0})
    ev = by["eval_multitrip"]
    c1 = [j for j in by["train_demo"].jobs if j.values["agent"] == "ddpg"]  # seeds 0, 1
    # per trip: sdp (SoC_N, cost, % of DP); ddpg seed 0 and seed 1 (SoC_N, cost)
    sdp = [(0.61, 420.0, 99.0), (0.625, 410.0, 98.0), (0.60, 430.0, 97.0)]  # cost ratios 1.05, 1.025, 1.075
    agent = [((0.60, 400.0), (0.579, 404.0)), ((0.62, 460.0), (0.60, 400.0)), ((0.59, 412.0), (0.61, 416.0))]
    for i, j in enumerate(ev.jobs):
        methods = {"dp": _method("dp", 100.0, 400.0), "sdp": _method("sdp", sdp[i][2], sdp[i][1], soc=sdp[i][0])}
        for seed, tj in enumerate(c1):
            soc, cost = agent[i][seed]
            methods[f"ddpg_s{seed}"] = _method("policy", 95.0 + i + seed, cost, str(tj.dir / "policy"), soc=soc)
        _finish(j, ev, {"cycle": j.values["cycle.trip_id"], "soc_initial": 0.6, "methods": methods})
    res, _ = collect(steps, tmp_path / "out")
    ot = res["over_trips"]["methods"]
    assert list(ot)[:2] == ["dp", "sdp"]
    assert ot["dp"] == {**ot["dp"], "trips": 3, "runs": 3, "soc_within": 3, "cost_within": 3, "meets_targets": True}
    s = ot["sdp"]
    assert (s["runs"], s["soc_within"], s["cost_within"], s["both_within"]) == (3, 2, 2, 1)
    assert s["pct_of_dp_median"] == 98.0 and s["pct_of_dp_worst"] == 97.0
    assert s["cost_ratio_median"] == pytest.approx(1.05) and s["cost_ratio_worst"] == pytest.approx(1.075)
    assert not s["meets_targets"]
    a = ot["ddpg / cycle1"]
    # SoC: 0.579 misses; cost: 460 (1.15) misses; both: 4 of 6
    assert (a["trips"], a["runs"], a["soc_within"], a["cost_within"], a["both_within"]) == (3, 6, 5, 5, 4)
    assert a["pct_of_dp_median"] == pytest.approx(96.5) and a["pct_of_dp_worst"] == pytest.approx(95.5)
    assert a["cost_ratio_worst"] == pytest.approx(1.075)  # trip 2: (1.15 + 1.0) / 2
    assert a["soc_share"] == pytest.approx(5 / 6) and not a["meets_targets"]
    md = "\n".join(over_trips_md(res["over_trips"]))
    assert "| sdp | 3 | 3 | 2/3 (67 %) | 2/3 (67 %) | 1/3 (33 %) | no | 98.00 | 97.00 | 1.050 | 1.075 |" in md


def test_the_goal_is_read_against_the_better_classical_causal_controller():
    """Item 6 of issue 26: reached only by a learned method at or above the better of ecms and sdp
    (here ecms, 99.4) that also meets both shares; otherwise the page names the frontier."""
    from hevems_cli.reproduce.report import goal_md

    def m(pct, ok, cost=1.04):
        return {"pct_of_dp_median": pct, "meets_targets": ok, "cost_ratio_median": cost}

    methods = {"dp": m(100.0, True, 1.0), "rule": m(95.0, False), "ecms": m(99.4, False, 1.09),
               "sdp": m(99.2, False), "a": m(99.5, False), "b": m(99.3, True)}
    text = "".join(goal_md({"methods": methods}))
    assert "not reached" in text and "99.40 % of DP (ecms)" in text
    assert "best learned median a 99.50 %" in text  # above ecms but its shares miss: not the goal
    methods["c"] = m(99.4, True)  # at the bar, both shares met
    text = "".join(goal_md({"methods": methods}))
    assert "reached by c;" in text and "not reached" not in text
    assert goal_md({"methods": {"dp": m(100.0, True), "a": m(99.0, True)}}) == []  # no classical causal row


def test_humanlike_is_a_step_of_the_full_profile_and_its_tables_reach_the_page(tmp_path):
    """The full profile runs `hev experiment humanlike` with its agent after the multi-trip steps;
    its summary.json (the stage's summary_doc) becomes the page's section with each household's
    own - others as the stage computed it; quick leaves it out and says so."""
    from hevems_cli.evaluation import households as hl
    from hevems_cli.reproduce.report import humanlike_md

    steps, _ = build_plan(load_profile("full", ["peers.enabled=false"]), tmp_path / "full")
    names = [s.name for s in steps]
    hl_step = steps[names.index("humanlike")]
    assert all(names.index(n) < names.index("humanlike") for n in names if n.startswith("train_multitrip"))
    assert hl_step.command[:4] == ["experiment", "humanlike", "--out", str(tmp_path / "full" / "humanlike")]
    assert "agent=ddpg_expert" in hl_step.command and hl_step.jobs[0].dir == hl_step.dir
    quick_steps, notes = build_plan(load_profile("quick", SMALL), tmp_path / "quick")
    assert "humanlike" not in {s.name for s in quick_steps} and any(n.startswith("human-like") for n in notes)
    # a stage output by hand: household A +1.0 and -2.0 points (mean -0.5), B +0.5
    rows = [{"household": h, "trip": t, "steps": 100, "own_pct_of_dp": o, "others_pct_of_dp": x,
             "own_cost_ratio": 1.02, "others_cost_ratio": 1.03, "own_soc_final": 0.6, "others_soc_final": 0.61}
            for h, t, o, x in (("A", "a3", 98.0, 97.0), ("A", "a4", 96.0, 98.0), ("B", "b3", 99.0, 98.5))]
    table = hl.household_table(rows)
    doc = {"command": "hev experiment humanlike", "wall_s": 1.0, "overall": hl.overall(table, rows),
           "households": table, "trips": rows, "config": {"agent": ""}, "agent": {},
           "splits": [{"household": "A", "earlier": ["a1", "a2"], "later": ["a3", "a4"], "others": ["b1"]},
                      {"household": "B", "earlier": ["b1", "b2"], "later": ["b3"], "others": ["a1"]}]}
    hl_step.dir.mkdir(parents=True)
    (hl_step.dir / "summary.json").write_text(json.dumps(hl.summary_doc(doc)))
    res, _ = collect(steps, tmp_path / "full")
    md = "\n".join(humanlike_md(res["humanlike"]))
    assert "| A | 2 / 2 | 97.00 | 97.50 | -0.50 [-2.00, +1.00] |" in md
    assert "| B | 2 / 1 | 99.00 | 98.50 | +0.50 [+0.50, +0.50] |" in md
    assert "mean over households +0.00 points (-0.50 to +0.50); own better in 1 of 2 households and 2 of 3 trips" in md
    assert "Agent" not in md
    res_quick, _ = collect(quick_steps, tmp_path / "quick")
    assert humanlike_md(res_quick["humanlike"])[0].startswith("Skipped (humanlike.enabled=false)")


def test_conf_digest_covers_the_stage_configs_not_the_reproduce_profiles(tmp_path):
    """A profile's values reach a job only through its (hashed) arguments; a stage YAML does not."""
    (tmp_path / "reproduce").mkdir()
    (tmp_path / "agent").mkdir()
    (tmp_path / "reproduce.yaml").write_text("seeds: [0]\n")
    (tmp_path / "reproduce" / "quick.yaml").write_text("seeds: [0]\n")
    (tmp_path / "agent" / "ddpg.yaml").write_text("lr: 1e-3\n")
    d0 = reproduce_plan.conf_digest(tmp_path)
    (tmp_path / "reproduce.yaml").write_text("seeds: [0, 1]\n")
    (tmp_path / "reproduce" / "quick.yaml").write_text("seeds: [1]\n")
    assert reproduce_plan.conf_digest(tmp_path) == d0
    (tmp_path / "agent" / "ddpg.yaml").write_text("lr: 1e-4\n")
    assert reproduce_plan.conf_digest(tmp_path) != d0
