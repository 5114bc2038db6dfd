"""OUT/results.json, OUT/results.md and OUT/figures/ of a reproduce run (and docs/results.md): the
seed's Table 3 beside ours, the other cycles, multi-trip generalisation, ablations, sensitivity,
the peer table, and readings computed from the figures (never written by hand)."""

from __future__ import annotations

import os
import platform
import shutil
import time
from pathlib import Path

from hevems_cli.io import atomic_write, write_json_atomic
from hevems_cli.reproduce import figures as reproduce_figures
from hevems_cli.reproduce import plan as reproduce_plan
from hevems_cli.reproduce.collect import collect

# seed Table 3 ("Equivalent Fuel Consumption for Different DRL Methods", on the real-world cycle;
# "Fuel Economy*" as printed, unit not given) and Lian et al. 2020 (RI-DDPG, Prius model, UDDS)
SEED_TABLE3 = {"dql": {"fuel_economy": 108.9, "train_h": 10.72},
               "ddpg": {"fuel_economy": 148.87, "train_h": 28.76},
               "ddpg_expert": {"fuel_economy": 208.15, "train_h": 8.24}}
SEED_NAMES = {"dql": "DQL", "ddpg": "Conventional DDPG", "ddpg_expert": "Modified DDPG"}
LIAN_2020 = "Lian et al. 2020 (RI-DDPG on a Prius model, UDDS): 93.3 % of DP, 3.57 vs 3.33 L/100 km (DP)"


def _f(x, fmt="{:.1f}") -> str:
    return "-" if x is None or (isinstance(x, float) and x != x) else fmt.format(x)


def _mm(m: dict, key: str, fmt="{:.1f}") -> str:
    """mean [min, max] over seeds (the mean alone with one seed)."""
    v = m.get(key)
    if v is None:
        return "-"
    sp = m.get("spread", {}).get(key)
    return fmt.format(v) + (f" [{fmt.format(sp[0])}, {fmt.format(sp[1])}]" if sp else "")


def table3_md(methods: dict, cycle: str) -> list[str]:
    lines = ["| method | seeds | % of DP | fuel L/100 km (as driven) | SoC-corrected L/100 km | final SoC | "
             "Eq. 10 cost vs DP % | training s | seed's Table 3: fuel economy* / training h |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---|"]
    for name, m in methods.items():
        seed = SEED_TABLE3.get(name)
        seed_txt = f"{SEED_NAMES[name]}: {seed['fuel_economy']} / {seed['train_h']} h" if seed else ""
        n = m.get("n_seeds") if m.get("agent") else "-"
        lines.append(f"| {name} | {n} | {_mm(m, 'pct_of_dp')} | {_mm(m, 'fuel_l_per_100km', '{:.2f}')} | "
                     f"{_mm(m, 'fuel_corrected_l_per_100km', '{:.2f}')} | {_mm(m, 'soc_final', '{:.3f}')} | "
                     f"{_mm(m, 'cost_vs_dp_pct')} | {_mm(m, 'train_wall_s', '{:.0f}')} | {seed_txt} |")
    lines.append(f"\n*on {cycle}; mean [min, max] over seeds; the seed's \"Fuel Economy\" column is printed "
                 "without a unit (higher is better there); its times are hours on its hardware.*")
    return lines


def cycles_md(cycles: dict) -> list[str]:
    names = list(dict.fromkeys(n for t in cycles.values() for n in t))
    lines = ["| method | " + " | ".join(cycles) + " |", "|---|" + "---:|" * len(cycles)]
    for n in names:
        lines.append(f"| {n} | " + " | ".join(_mm(cycles[c].get(n, {}), "pct_of_dp") for c in cycles) + " |")
    return lines


def multi_trip_md(multi: dict) -> list[str]:
    if "skipped" in multi:
        return [f"Skipped: {multi['skipped']}."]
    if not multi.get("per_trip"):
        return ["No held-out trip evaluated yet (the eval_multitrip step has not finished)."]
    lines = [f"Trained on {len(multi['train_trips'])} CMAP trips (conf/split/); evaluated on "
             f"{len(multi['held_out'])} held-out trips of households no agent saw.", "",
             "| agent / training set | trips | % of DP median | mean | worst | final SoC range | Eq. 10 cost vs DP % median |",
             "|---|---:|---:|---:|---:|---|---:|"]
    for k, s in multi["summary"].items():
        lines.append(f"| {k.replace('|', ' / ')} | {s['trips']} | {_f(s['pct_of_dp_median'])} | {_f(s['pct_of_dp_mean'])} | "
                     f"{_f(s['pct_of_dp_min'])} | {_f(s['soc_final_min'], '{:.3f}')}-{_f(s['soc_final_max'], '{:.3f}')} | "
                     f"{_f(s['cost_vs_dp_pct_median'])} |")
    for a, w in multi["multi_trip_vs_cycle1"].items():
        lines.append(f"\n{a}: multi-trip training is better than cycle1 alone on {w['trips_multi_trip_better']} of "
                     f"{w['trips']} held-out trips (median difference {w['median_difference_pct_points']:+.1f} "
                     "points of % of DP).")
    lines += ["", "Per trip (% of DP; mean over seeds):", "",
              "| trip | " + " | ".join(k.replace("|", " / ") for k in multi["summary"]) + " |",
              "|---|" + "---:|" * len(multi["summary"])]
    for trip, v in multi["per_trip"].items():
        lines.append(f"| {trip} | " + " | ".join(_f(v.get(k, {}).get("pct_of_dp")) for k in multi["summary"]) + " |")
    return lines


CLASSICAL_CAUSAL = ("ecms", "sdp")  # the causal controllers a learned one must beat (issue 26 item 6)


def goal_md(ot: dict) -> list[str]:
    """Issue 26 item 6 read off the over-trips table: is a learned controller's median % of DP at or
    above the better of A-ECMS and SDP, with both shares met? Else the frontier: the best learned
    median beside the two."""
    methods = ot.get("methods") or {}
    classical = {k: methods[k] for k in CLASSICAL_CAUSAL if methods.get(k, {}).get("pct_of_dp_median") is not None}
    learned = {k: m for k, m in methods.items()
               if k not in ("dp", "rule", *CLASSICAL_CAUSAL) and m.get("pct_of_dp_median") is not None}
    if not classical or not learned:
        return []
    bar_name = max(classical, key=lambda k: classical[k]["pct_of_dp_median"])
    bar = classical[bar_name]["pct_of_dp_median"]
    reached = [k for k, m in learned.items() if m["pct_of_dp_median"] >= bar and m["meets_targets"]]
    best = max(learned, key=lambda k: learned[k]["pct_of_dp_median"])
    b = learned[best]
    frontier = (f"best learned median {best} {b['pct_of_dp_median']:.2f} % of DP (cost / DP {b['cost_ratio_median']:.3f}, "
                f"targets {'met' if b['meets_targets'] else 'not met'}) beside "
                + ", ".join(f"{k} {m['pct_of_dp_median']:.2f} % (cost / DP {m['cost_ratio_median']:.3f})"
                            for k, m in classical.items()))
    if reached:
        return ["", f"Goal (a learned controller at or above the better of {', '.join(classical)}, {bar:.2f} % of DP "
                f"({bar_name}), with both targets met): reached by {', '.join(reached)}; {frontier}."]
    return ["", f"Goal (a learned controller at or above the better of {', '.join(classical)}, {bar:.2f} % of DP "
            f"({bar_name}), with both targets met): not reached; the frontier: {frontier}."]


def over_trips_md(ot: dict) -> list[str]:
    """Issue 26 item 5: every method over the held-out trips x seeds, shares of runs meeting each bound."""
    if not ot.get("methods"):
        return ["No held-out trip evaluated yet (the eval_multitrip step has not finished)."]
    tol, bound = ot["soc_tol"], ot["cost_bound"]
    ts, tc = 100 * ot["soc_share_target"], 100 * ot["cost_share_target"]
    return [f"Every method on the held-out trips, each seed a run (dp, rule, ecms and sdp are deterministic: "
            f"one run a trip). Bounds: SoC_N within +-{tol:g} of SoC_0; Eq. 10 cost <= {bound:g} x DP's on the "
            f"trip; targets (issue 26): the first on >= {ts:.0f} % of the runs, the second on >= {tc:.0f} %. "
            "Median and worst trip: over the trips, a trip's figure being the mean over its runs.", "",
            *over_trips_table(ot["methods"], tol, bound)]


def over_trips_table(methods: dict, tol: float, bound: float) -> list[str]:
    """The table of `judge_over_trips` results (method -> figures), one row a method (also the fleet
    table's, `hevems_cli.evaluation.fleet`)."""
    lines = [f"| method | trips | runs | SoC within +-{tol:g} | cost <= {bound:g}x DP | both | targets met | "
             "% of DP median | worst trip | cost / DP median | worst trip |",
             "|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|"]
    for name, m in methods.items():
        def share(k, m=m):
            return f"{m[k + '_within']}/{m['runs']} ({100 * m[k + '_share']:.0f} %)"
        lines.append(f"| {name} | {m['trips']} | {m['runs']} | {share('soc')} | {share('cost')} | {share('both')} | "
                     f"{'yes' if m['meets_targets'] else 'no'} | {_f(m['pct_of_dp_median'], '{:.2f}')} | "
                     f"{_f(m['pct_of_dp_worst'], '{:.2f}')} | {_f(m['cost_ratio_median'], '{:.3f}')} | "
                     f"{_f(m['cost_ratio_worst'], '{:.3f}')} |")
    return lines


def ablations_md(abl: dict) -> list[str]:
    if not abl:
        return ["Not run."]
    full = abl.get("full", {}).get("pct_of_dp")
    lines = ["| ddpg_expert | seeds | % of DP | change vs all pieces on (points) | final SoC | Eq. 10 cost vs DP % |",
             "|---|---:|---:|---:|---:|---:|"]
    for k, m in abl.items():
        d = None if full is None or m.get("pct_of_dp") is None or k == "full" else m["pct_of_dp"] - full
        lines.append(f"| {'all pieces on' if k == 'full' else k} | {m['n_seeds']} | {_mm(m, 'pct_of_dp')} | "
                     f"{_f(d, '{:+.1f}')} | {_mm(m, 'soc_final', '{:.3f}')} | {_mm(m, 'cost_vs_dp_pct')} |")
    lines.append("")
    sp = abl.get("full", {}).get("spread", {}).get("pct_of_dp")
    lo, hi = sp if sp else (full, full)
    for k, m in abl.items():
        v = m.get("pct_of_dp")
        if k == "full" or v is None or full is None:
            continue
        if not sp:
            lines.append(f"- {k}: {v:.1f} vs {full:.1f} % of DP with every piece on (one seed: no spread "
                         "to judge the difference against).")
            continue
        where = "below" if v < lo else "above" if v > hi else "within"
        lines.append(f"- {k}: {v:.1f} % of DP, {where} the range of the agent with every piece on "
                     f"({lo:.1f}-{hi:.1f} over {abl['full']['n_seeds']} seeds).")
    return lines


def sensitivity_md(sens: dict, nominal: dict | None = None) -> list[str]:
    """Per variant, % of DP of each method; first the nominal model's row (the Table 3 cycle)."""
    if not sens:
        return ["Not run."]
    found = list(dict.fromkeys(k for v in sens.values() for k in v if k != "dp"))
    cols = [c for c in found if "trained" not in c] + sorted(c for c in found if "nominal" in c) + \
        sorted(c for c in found if "on the variant" in c)
    lines = ["| variant | " + " | ".join(cols) + " |", "|---|" + "---:|" * len(cols)]
    if nominal:
        def nom(c):
            return (nominal.get(c.split(" trained nominal")[0]) or {}).get("pct_of_dp") if "variant" not in c else None
        lines.append("| nominal model | " + " | ".join(_f(nom(c)) for c in cols) + " |")
    for var, v in sens.items():
        lines.append(f"| {var} | " + " | ".join(_f((v.get(c) or {}).get("pct_of_dp")) for c in cols) + " |")
    lines.append("\n*% of DP of each method under the variant's model (DP re-solved on it); 'trained nominal' is "
                 "the default-budget policy trained on the nominal model.*")
    lines.append("")
    for var, v in sens.items():
        order = [c for c in sorted(cols, key=lambda c: -((v.get(c) or {}).get("pct_of_dp") or -1e9))
                 if (v.get(c) or {}).get("pct_of_dp") is not None]
        if order:
            lines.append(f"- {var}: " + " > ".join(order))
    if "soc_ref07" in sens:
        lines.append("- With SoC_ref 0.7 and SoC_0 0.6, DP minimises Eq. 10, whose charge-sustaining term pulls "
                     "the SoC towards 0.7, not the SoC-corrected fuel: a method can score above 100 % of DP there.")
    return lines


def humanlike_md(h: dict) -> list[str]:
    """`hev experiment humanlike`'s tables (docs/sdp.md, "Human-like"; per trip: OUT/humanlike/humanlike.md)."""
    if not h or "skipped" in h and "overall" not in h:
        return [f"Skipped ({h.get('skipped', 'not run')}); `hev experiment humanlike` runs it alone (docs/sdp.md)."]
    from hevems_cli.evaluation.households import markdown_summary  # the stage's own tables

    return [f"`{h['command']}` (issue 26 item 4; choices and method: docs/sdp.md, \"Human-like\"). Each held-out "
            "household's trips sorted by start time: the earlier half builds the \"own\" side, the later half is "
            "judged, both sides closed loop from SoC_0 = 0.6 against DP on the same trip; own - others > 0: the "
            "household's own history helps. Per trip: `humanlike/humanlike.md` in the output folder.", "",
            *markdown_summary(h)]


def peers_md(peers: dict) -> list[str]:
    if "skipped" in peers:
        if "pip install" in peers["skipped"]:
            return [f"Skipped: Stable-Baselines3 is not installed (`{peers['skipped']}`, then re-run: the "
                    "finished steps are skipped)."]
        return [f"Skipped ({peers['skipped']})."]
    rows = peers.get("rows") or []
    lines = [f"`{peers.get('command', 'hev bench peers')}`: cycle {peers.get('cycle')}, {peers.get('episodes')} "
             "episodes each (the same env steps).", "",
             "| method | settings | gap to DP % | final SoC | Eq. 10 cost vs DP % | wall s | env steps/s | "
             "episodes to 5 % | to 3 % |", "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r.get('method')} | {r.get('settings', 'seed')} | {_f(r.get('gap_to_dp_pct'))} | "
                     f"{_f(r.get('soc_final'), '{:.3f}')} | {_f(r.get('cost_vs_dp_pct'))} | {_f(r.get('wall_s'), '{:.0f}')} | "
                     f"{_f(r.get('env_steps_per_s'), '{:.0f}')} | {r.get('episodes_to_5pct') or '-'} | "
                     f"{r.get('episodes_to_3pct') or '-'} |")
    lines += [f"\n{x}" for x in peers.get("verdict", [])]
    return lines


def readings(res: dict) -> list[str]:
    """The seed's claims against our figures, computed."""
    m = res["methods"]
    out = []
    agents = [a for a in ("ddpg_expert", "ddpg", "dql") if m.get(a, {}).get("pct_of_dp") is not None]
    if agents:
        order = sorted(agents, key=lambda a: -m[a]["pct_of_dp"])
        holds = order[0] == "ddpg_expert"
        out.append(f"- Fuel (Table 3, {res['table3_cycle']}, our default budget): " + " > ".join(
            f"{a} {m[a]['pct_of_dp']:.1f} %" for a in order) + f" of DP. The seed's order (modified DDPG best) "
            f"{'holds' if holds else 'does not hold'} here.")
        t = [a for a in agents if m[a].get("train_wall_s")]
        if t:
            fastest = min(t, key=lambda a: m[a]["train_wall_s"])
            out.append("- Training time: " + ", ".join(f"{a} {m[a]['train_wall_s']:.0f} s" for a in t) +
                       f"; fastest {fastest} (the seed: modified DDPG 8.24 h < DQL 10.72 h < conventional DDPG 28.76 h; "
                       "ours is wall time for a fixed episode budget, not time to converge).")
    for a in agents:
        if m.get("rule", {}).get("pct_of_dp") is not None:
            better = m[a]["pct_of_dp"] > m["rule"]["pct_of_dp"]
            out.append(f"- {a} {'beats' if better else 'does not beat'} the rule baseline "
                       f"({m[a]['pct_of_dp']:.1f} vs {m['rule']['pct_of_dp']:.1f} % of DP).")
    sdp = m.get("sdp", {}).get("pct_of_dp")
    if sdp is not None and agents:
        out.append("- Against SDP (the causal optimum of the driver model, " + f"{sdp:.1f} % of DP): " + ", ".join(
            f"{a} {'above' if m[a]['pct_of_dp'] > sdp else 'not above'} ({m[a]['pct_of_dp']:.1f} %)" for a in agents) + ".")
    return out


def _provenance(cfg, out: Path, wall_s: float, walls: dict, steps=()) -> dict:
    commit = reproduce_plan.head_commit()
    from hevems_cli.bench import cpu_name  # lazy: torch

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return {"profile": str(cfg.name), "commit": commit, "job_commits": reproduce_plan.job_commits(list(steps)),
            "machine": cpu_name(), "load_at_report": load,
            "python": platform.python_version(), "date": time.strftime("%Y-%m-%d %H:%M %Z"),
            "wall_s_this_invocation": wall_s, "out": str(out)}


# a pointer, not a figure of this run: `hev validate` and the demo on vehicle=prius_measured are not reproduce steps
MEASURED_CAR = ("The figures above use the seed's hot, load-free vehicle, which uses about a fifth less fuel on "
                "the FTP than the 2004-2009 Prius did on the dynamometer. `hev validate` holds the model against "
                "the EPA's values and `vehicle=prius_measured` adds what the test adds (docs/validation.md); "
                "whether the ranking and the % of DP change with it: docs/validation.md, \"What it changes\".")


def markdown(res: dict, figs: list[str], out: Path) -> str:
    """The results page; `figs`: the figures' paths relative to where the page is written."""
    p = res["provenance"]
    total = sum(v for v in res["step_wall_s"].values() if v)
    lines = [f"# Reproducing the seed's experiments: profile `{p['profile']}`", "",
             f"*Made by `hev experiment reproduce{' --quick' if p['profile'] == 'quick' else ''}` on {p['machine']}, "
             f"{p['date']}, commit {p['commit']}; steps' wall time {total / 60:.1f} min "
             f"(this invocation {p['wall_s_this_invocation'] / 60:.1f} min). Output: `{p['out']}`."
             f"{_jobs_ran_at(p.get('job_commits') or {})}*", ""]
    if p["profile"] == "quick":
        lines += ["**Quick profile: a tiny budget (a few episodes, 1 seed) that checks the pipeline end to end. "
                  "Its figures are not results; `make reproduce` runs the full profile.**", ""]
    lines += ["`make reproduce` (`hev experiment reproduce`, profile conf/reproduce.yaml) prints its plan with each "
              "step's estimated time, runs each step as a `hev` multirun (logs in OUT/logs/, progress in "
              "OUT/reproduce.log) and resumes after a kill: a job finished with the same arguments is skipped "
              "(the arguments are compared, not the conf/ files they compose: a job that ran with other conf/ "
              "files is named in a warning; delete its folder to rerun it). "
              "`make reproduce-quick` (conf/reproduce/quick.yaml) is the same pipeline with a tiny budget. "
              "% of DP = 100 x DP's SoC-corrected fuel / the method's (docs/eval.md); Eq. 10 cost vs DP = "
              "100 x (cost / DP's cost - 1) on the same cycle, the charge-sustaining term included.", "",
              "What the profile cuts:", *[f"- {c}" for c in res["cut"]], "",
              "## Table 3", "", *table3_md(res["methods"], res["table3_cycle"]), "",
              "For context: " + LIAN_2020 + ".", "", "Readings:", *readings(res), "",
              "## % of DP on every evaluation cycle", "", *cycles_md(res["cycles"]), "",
              "## Multi-trip (\"human-like\") training, held-out vehicles", "", *multi_trip_md(res["multi_trip"]), "",
              "## Causal controllers judged over trips (held-out vehicles)", "",
              *over_trips_md(res.get("over_trips") or {}), *goal_md(res.get("over_trips") or {}), "",
              "## Human-like: does a driver's own history help? (held-out households)", "",
              *humanlike_md(res.get("humanlike") or {}), "",
              "## Ablations (ddpg_expert, one guidance piece off)", "", *ablations_md(res["ablations"]), "",
              "## Sensitivity (the seed's inconsistent parameters, mass +/-10 %)", "", *sensitivity_md(res["sensitivity"], res["cycles"].get(res.get("sensitivity_cycle") or "")), "",
              "## Stable-Baselines3 side by side", "", *peers_md(res["peers"]), "",
              "## The measured car", "", MEASURED_CAR, "",
              "## Figures", "", f"PNG files written by the run (under `{p['out']}/figures/`):", "",
              *[f"![{Path(f).stem}]({f})\n" for f in figs]]
    return "\n".join(lines)


def _jobs_ran_at(commits: dict[str, int]) -> str:
    """' Jobs ran at commit A (n jobs), B (m jobs).' (a re-run skips finished jobs: several commits)."""
    known = [f"{c} ({n} job{'s' if n != 1 else ''})" for c, n in commits.items() if c]
    unknown = commits.get("", 0)
    if not known and not unknown:
        return ""
    text = f" Jobs ran at commit {', '.join(known)}" if known else " Jobs ran"
    if unknown:
        text += f"{'; ' if known else ' '}{unknown} job(s) before their commit was recorded"
    return text + "."


def _powertrain(cycle: str):
    from hevems_cli.configs import compose_typed  # lazy: Hydra
    from hevems_cli.model.build import build_powertrain

    return build_powertrain(compose_typed("eval", [f"cycle={cycle}"]).vehicle)


def write_figures(res: dict, rows_by_cycle: dict, out: Path) -> list[Path]:
    fig_dir = out / "figures"
    figs: list[Path] = []
    for cyc, rows in rows_by_cycle.items():
        if cyc == res["table3_cycle"]:  # Fig. 9/10: the unseen cycle
            figs += reproduce_figures.trajectory_figures(rows, cyc, fig_dir, "fig9_10", _powertrain(cyc))
        elif cyc == "udds":  # Fig. 4/5
            figs += reproduce_figures.trajectory_figures(rows, cyc, fig_dir, "fig4_5")
    figs.append(reproduce_figures.reward_band_figure(res["train_runs"], fig_dir / "fig7_8_rewards.png"))
    mt = reproduce_figures.multi_trip_figure(res["multi_trip"], fig_dir / "multi_trip_pct_of_dp.png")
    if mt is not None:
        figs.append(mt)
    if "overall" in (res.get("humanlike") or {}):  # the stage's own figures (own minus others per household)
        figs += [f for f in (out / "humanlike" / n for n in ("humanlike.png", "humanlike_agent.png")) if f.exists()]
    return figs


def write_all(cfg, steps, notes, out: Path, wall_s: float, walls: dict, docs: Path | None, log=print) -> list[Path]:
    peers_note = next((n for n in notes if n.startswith("peers:")), None)
    res, rows_by_cycle = collect(steps, out, peers_note)
    res["cut"] = notes
    res["sensitivity_cycle"] = str(cfg.sensitivity.eval_cycle)
    res["provenance"] = _provenance(cfg, out, wall_s, walls, steps)
    figs = write_figures(res, rows_by_cycle, out)
    res["figures"] = [str(f.relative_to(out)) for f in figs]
    write_json_atomic(out / "results.json", res)
    md = markdown(res, [str(f.relative_to(out)) for f in figs], out)
    written = [out / "results.json", _write_text(out / "results.md", md)]
    if docs is not None:
        # the page's figures go beside it (docs/figures/results/), so the committed page shows them
        fig_dir = docs.parent / "figures" / docs.stem
        docs_figs = _copy_figures(figs, fig_dir)
        written.append(_write_text(docs, markdown(res, [str(f.relative_to(docs.parent)) for f in docs_figs], out)))
    return written


def _copy_figures(figs: list[Path], fig_dir: Path) -> list[Path]:
    """`figs` into `fig_dir` (each through a temporary file), the PNGs of an earlier run removed."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    copied = []
    for f in figs:
        copied.append(atomic_write(fig_dir / f.name, lambda tmp, src=f: shutil.copyfile(src, tmp)))
    for stale in set(fig_dir.glob("*.png")) - set(copied):
        stale.unlink()
    return copied


def _write_text(path: Path, text: str) -> Path:
    return atomic_write(path, lambda tmp: tmp.write_text(text))
