"""One function per generated block: run the commands (through `Runs`), return what they made.

A producer returns `Made(commands, body)`: the commands a reader types to get the same figures
(the caption quotes them) and the block's text. Fast producers run stages with tracking and
figures off (`runs.UNTRACKED`, `*.plots=false`), which changes no number they quote.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from hevems_cli.configs import compose_typed
from hevems_cli.errors import HevError
from hevems_cli.evaluation.report import text_table
from hevems_dev.docs.runs import UNTRACKED, Runs

DP_CYCLES = ("udds", "hwfet", "wltc_class3b", "nedc", "cycle1", "cycle2")
SIMULATE_CYCLES = ("udds", "cycle1", "cycle2")
NAMED_TRIPS = (("cycle1", "training"), ("cycle2", "unseen"))
# tight band for "DP at the rule's final SoC": 1e-4 SoC is 2.9 A*s of the 8.1 Ah battery
PINNED_TOL = 0.0001
# README's examples of bad input: a typo'd key, and unknown options under -m
ERROR_EXAMPLES = (("simulate", "vehicle.mass_kgg=1500"), ("train", "-m", "agent=dqll"),
                  ("dp", "-m", "cycle=udds,nope"))


@dataclass(frozen=True)
class Made:
    commands: tuple[str, ...]
    body: str


def scratch_folder(args: tuple[str, ...]) -> str:
    """A sweep's own folder in the scratch space: two different sweeps never share job folders."""
    return f"{args[0]}_sweep_{hashlib.sha256(repr(args).encode()).hexdigest()[:10]}"


def _sweep(runs: Runs, stage: str, key: str, values: tuple[str, ...], *extra: str) -> tuple[str, list[dict]]:
    """`hev STAGE -m KEY=V1,V2,... EXTRA` with the basic launcher (jobs in order): the command and
    one summary per value."""
    args = (stage, "-m", f"{key}={','.join(values)}", *extra, *UNTRACKED, "hydra/launcher=basic")
    folder = scratch_folder(args)
    done = runs.hev(*args, f"hydra.sweep.dir={folder}")
    summaries = [runs.summary(f"{folder}/{i}") for i in range(len(values))]
    for i, (value, s) in enumerate(zip(values, summaries, strict=True)):
        if key == "cycle" and s.get("cycle") != value:
            raise HevError(f"{folder}/{i}: job for cycle {value} reports cycle {s.get('cycle')}")
    return done.command, summaries


def dp_sweep(runs: Runs) -> tuple[str, list[dict]]:
    extra = ("dp.cache=false", "dp.plots=false", "dp.progress=false")
    return _sweep(runs, "dp", "cycle", DP_CYCLES, *extra)


def simulate_sweep(runs: Runs) -> tuple[str, list[dict]]:
    return _sweep(runs, "simulate", "cycle", SIMULATE_CYCLES, "plots=false")


def dp_figures(runs: Runs) -> Made:
    """docs/dp.md: DP on six cycles at the default grid (timings are `hev bench dp`'s)."""
    command, summaries = dp_sweep(runs)
    rows = ["| cycle | steps | fuel g | L/100 km | mpg | SoC_N | cost g |", "|---|---|---|---|---|---|---|"]
    rows += [f"| {s['cycle']} | {s['steps']} | {s['fuel_g']:.2f} | {s['fuel_l_per_100km']:.3f} | {s['mpg']:.1f} "
             f"| {s['soc_final']:.4f} | {s['cost_total']:.2f} |" for s in summaries]
    return Made((command,), "\n".join(rows))


def _pinned_dp(runs: Runs, cycle: str, soc_final: float) -> tuple[str, dict]:
    """DP on `cycle`, fuel only (delta = 0), with SoC_N pinned to `soc_final`."""
    done = runs.hev("dp", f"cycle={cycle}", "problem.delta=0", f"dp.terminal_soc={soc_final:.5f}",
                    f"dp.terminal_tol={PINNED_TOL:g}", "dp.cache=false", "dp.plots=false", "dp.progress=false",
                    *UNTRACKED, "hydra.run.dir=dp_pinned")
    return done.command, runs.summary("dp_pinned")


def rule_udds(runs: Runs) -> Made:
    """README: the rule baseline on UDDS, DP beside it, and the rule's share of DP's economy."""
    sim_command, sims = simulate_sweep(runs)
    dp_command, dps = dp_sweep(runs)
    rule, dp = sims[0], dps[0]
    pin_command, pinned = _pinned_dp(runs, "udds", rule["soc_final"])
    table = ["| cycle | fuel g | L/100 km | mpg | SoC 0.6 → | km |", "|---|---|---|---|---|---|",
             f"| UDDS | {rule['fuel_g']:.1f} | {rule['fuel_l_per_100km']:.3f} | {rule['mpg']:.1f} "
             f"| {rule['soc_final']:.3f} | {rule['distance_km']:.2f} |"]
    share = 100.0 * pinned["fuel_g"] / rule["fuel_g"]
    text = (f"DP on UDDS (charge-sustaining, default grid): {dp['fuel_g']:.1f} g, {dp['fuel_l_per_100km']:.3f} "
            f"L/100 km. DP pinned at the rule's final SoC ({rule['soc_final']:.4f}, fuel only) uses "
            f"{pinned['fuel_g']:.1f} g, so the rule reaches {share:.1f} % of DP's fuel economy at the same final SoC.")
    return Made((sim_command, dp_command, pin_command), "\n".join(table) + "\n\n" + text)


def _ingest(runs: Runs) -> tuple[str, dict, Path]:
    done = runs.hev("ingest", "output=fresh_catalog", *UNTRACKED, "hydra.run.dir=ingest")
    return done.command, runs.summary("ingest"), runs.scratch / "fresh_catalog"


def ingest_counts(runs: Runs) -> Made:
    """docs/ingest.md: what `hev ingest` makes of the shipped logs."""
    command, s, catalog_dir = _ingest(runs)
    catalog = pd.read_parquet(catalog_dir / "catalog.parquet")
    by_source = catalog["source"].value_counts()
    text = (f"`hev ingest` of the shipped logs: {s['files_in']} files ({s['files_rejected']} rejected), "
            f"{s['trips']} trips ({by_source.get('cmap', 0)} real CMAP trips, {by_source.get('can10hz', 0)} "
            f"synthetic 10 Hz trips; {s['trips_dropped_short']} too short, dropped), {s['rows_in']:,} rows in, "
            f"{s['rows_out']:,} rows of 1 s out, {s['repairs']} drop-outs repaired.")
    return Made((command,), text)


def _trip_row(name: str, role: str, trip: pd.Series) -> str:
    repairs = f"{trip['repairs']} drop-out{'' if trip['repairs'] == 1 else 's'} repaired"
    return (f"| `{name}` ({role}) | `{trip['trip_id']}` | {trip['vehicle_id']} | {trip['duration_s']:.0f} s "
            f"| {trip['distance_km']:.2f} km | {trip['mean_speed_kmh']:.1f} / {trip['max_speed_kmh']:.1f} km/h "
            f"| {100 * trip['idle_fraction']:.0f} % | {repairs}, {trip['repaired_s']:.0f} s, "
            f"longest {trip['max_gap_s']:.0f} s |")


def ingest_cycles(runs: Runs) -> Made:
    """docs/ingest.md: cycle1 and cycle2 in a fresh catalog, and the rule baseline on them."""
    command, _s, catalog_dir = _ingest(runs)
    catalog = pd.read_parquet(catalog_dir / "catalog.parquet").set_index("trip_id", drop=False)
    rows = ["| name | trip id | vehicle | duration | distance | mean / max speed | idle | repairs |",
            "|---|---|---|---|---|---|---|---|"]
    for name, role in NAMED_TRIPS:
        trip_id = compose_typed("simulate", [f"cycle={name}"]).cycle.trip_id
        if trip_id not in catalog.index:
            raise HevError(f"conf/cycle/{name}.yaml: trip_id {trip_id!r} is not in a fresh `hev ingest` catalog")
        rows.append(_trip_row(name, role, catalog.loc[trip_id]))
    sim_command, sims = simulate_sweep(runs)
    rule = "; ".join(f"{s['cycle']} {s['fuel_g']:.1f} g, {s['fuel_l_per_100km']:.3f} L/100 km, {s['mpg']:.1f} mpg, "
                     f"SoC 0.600 → {s['soc_final']:.3f}" for s in sims if s["cycle"] in dict(NAMED_TRIPS))
    return Made((command, sim_command), "\n".join(rows) + f"\n\nRule baseline: {rule}.")


def cli_errors(runs: Runs) -> Made:
    """README: what a typo and unknown options print, and the exit code."""
    lines, commands = [], []
    for args in ERROR_EXAMPLES:
        done = runs.hev(*args, check=False)
        commands.append(done.command)
        out = [ln for ln in (done.stdout + done.stderr).splitlines() if ln.strip()]
        lines += [f"$ {done.command}", *out, f"(exit code {done.returncode})", ""]
    return Made(tuple(commands), "```\n" + "\n".join(lines).rstrip() + "\n```")


# ---- slow blocks -------------------------------------------------------------------------------------

def _eval_summary_path(from_dir: Path) -> Path:
    """The eval summary.json of a `hev demo` output root, an eval run folder, or the file itself."""
    for candidate in (from_dir / "eval" / "summary.json", from_dir / "summary.json", from_dir):
        if candidate.is_file():
            return candidate
    raise HevError(f"--from {from_dir}: no eval/summary.json or summary.json there (a `hev demo` output "
                   "folder, e.g. outputs/demo/<time>, or a `hev eval` run folder)")


def demo_reading(summary: dict) -> str:
    """The figures the README's prose quotes, from the same summary: Eq. 10 cost against DP's,
    % of DP, and how far the agents' final SoC is from where they started."""
    methods = summary["methods"]
    dp_cost = methods["dp"]["cost_total"]
    agents = [n for n, m in methods.items() if m.get("kind") == "policy"]
    cost = ", ".join(f"{n} {m['cost_total'] / dp_cost:.2f}×" for n, m in methods.items() if n != "dp")
    pct = ", ".join(f"{n} {m['pct_of_dp']:.1f} %" for n, m in methods.items()
                    if n != "dp" and m.get("pct_of_dp") is not None)
    soc0 = summary["soc_initial"]
    drift = max((abs(methods[n]["soc_final"] - soc0) for n in agents), default=0.0)
    return (f"Eq. 10 cost against DP's: {cost}. SoC-corrected fuel economy, % of DP: {pct}. "
            f"Largest |SoC_N − SoC_0| of the agents: {drift:.3f}.")


def demo(runs: Runs) -> Made:
    """README: the comparison table `hev demo` prints, from an existing run (`--from`) or a new one."""
    if runs.from_dir is None:
        from_dir = runs.root / "outputs" / "demo" / time.strftime("docs-%Y-%m-%d_%H-%M-%S")
        runs.hev("demo", "--out", str(from_dir))
        origin = "a new run"
    else:
        from_dir = runs.from_dir
        origin = "an existing run: date, commit and machine above are of this rendering, the run's are its folder's"
    path = _eval_summary_path(from_dir)
    summary = json.loads(path.read_text())
    written = time.strftime("%Y-%m-%d %H:%M", time.localtime(os.path.getmtime(path)))
    where = os.path.relpath(path, runs.root) if path.is_relative_to(runs.root) else str(path)
    body = (f"From `{where}` (written {written}; {origin}); comparison on {summary['cycle']}:\n\n"
            f"```\n{text_table(summary)}\n```\n\n{demo_reading(summary)}")
    return Made(("hev demo",), body)


def bench_table(stdout: str) -> str:
    """A benchmark's printed result: from its `machine:` line on (the progress lines before it left out)."""
    lines = stdout.rstrip().splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.startswith("machine:")), 0)
    return "\n".join(lines[start:])


def bench(name: str):
    """A producer for `hev bench NAME` (with `--quick` under `python -m hevems_dev.docs --quick`): its printed output."""

    def produce(runs: Runs) -> Made:
        args = ("bench", name, *(("--quick",) if runs.quick else ()))
        done = runs.hev(*args, in_root=True)  # the generated logs and numba caches of earlier runs
        return Made((done.command,), "```\n" + bench_table(done.stdout) + "\n```")

    produce.__doc__ = f"BENCHMARKS.md: the output of `hev bench {name}`."
    return produce


# ---- docs/controllers.md: adaptive ECMS against DP and the rule (slow: ~15 `hev eval` jobs each) -------

ECMS_CYCLES = ("udds", "hwfet", "wltc_class3b", "la92", "cycle1", "cycle2")
KP_CYCLES = ("udds", "hwfet", "wltc_class3b", "la92")
KP_VALUES = ("0", "1000", "2000", "4000")
GRID_CYCLES = ("udds", "hwfet", "cycle1", "cycle2")
GRID_STEPS_W = ("500", "250", "100", "50")


def _grid_sweep(runs: Runs, stage: str, key: str, values: tuple[str, ...], cycles: tuple[str, ...],
                *extra: str) -> tuple[str, dict[tuple[str, str], dict]]:
    """`hev STAGE -m KEY=V1,... cycle=C1,... EXTRA`: summary per (value, cycle). Hydra's basic
    launcher runs the product with the last override fastest; each job's cycle is checked."""
    args = (stage, "-m", f"{key}={','.join(values)}", f"cycle={','.join(cycles)}", *extra, *UNTRACKED,
            "hydra/launcher=basic")
    folder = scratch_folder(args)
    done = runs.hev(*args, f"hydra.sweep.dir={folder}")
    out = {}
    for i, (value, cycle) in enumerate((v, c) for v in values for c in cycles):
        summary = runs.summary(f"{folder}/{i}")
        if summary.get("cycle") != cycle:
            raise HevError(f"{folder}/{i}: job for cycle {cycle} reports cycle {summary.get('cycle')}")
        out[(value, cycle)] = summary
    return done.command, out


def _ecms_row(cycle: str, name: str, ev: dict, low: dict) -> str:
    m, dp = ev["methods"][name], ev["methods"]["dp"]
    pct = f"**{m['pct_of_dp']:.2f}**" if name == "ecms" else f"{m['pct_of_dp']:.2f}"
    return (f"| {cycle} | {name} | {m['fuel_g']:.1f} | {m['soc_final']:.3f} | {low['soc_min']:.3f} "
            f"| {m['fuel_corrected_g']:.1f} | {dp['fuel_corrected_g']:.1f} | {pct} | {m['cost_total']:.1f} "
            f"| {dp['cost_total']:.1f} |")


def ecms_vs_dp(runs: Runs) -> Made:
    """docs/controllers.md: ECMS and the rule against DP on six cycles (`hev eval` without a policy)."""
    ev_command, evals = _grid_sweep(runs, "eval", "eval.ecms.k_p", ("2000",), ECMS_CYCLES, "eval.plots=false")
    sim_command, sims = _grid_sweep(runs, "simulate", "controller", ("ecms", "rule"), ECMS_CYCLES, "plots=false")
    rows = ["| cycle | method | fuel g | SoC_N | lowest SoC | corrected g | DP corrected g | % of DP | Eq. 10 cost "
            "| DP cost |", "|---|---|---|---|---|---|---|---|---|---|"]
    ecms_pct, above_rule, cost_over = [], [], []
    for cycle in ECMS_CYCLES:
        ev = evals[("2000", cycle)]
        rows += [_ecms_row(cycle, name, ev, sims[(name, cycle)]) for name in ("ecms", "rule")]
        ms = ev["methods"]
        ecms_pct.append(ms["ecms"]["pct_of_dp"])
        above_rule.append(ms["ecms"]["pct_of_dp"] - ms["rule"]["pct_of_dp"])
        cost_over.append(100.0 * (ms["ecms"]["cost_total"] / ms["dp"]["cost_total"] - 1.0))
    lambda0 = evals[("2000", ECMS_CYCLES[0])]["methods"]["ecms"]["lambda0_g_per_soc"]
    reading = (f"ECMS (λ₀ = {lambda0:.1f} g per unit SoC from vehicle data): "
               f"{min(ecms_pct):.1f}-{max(ecms_pct):.1f} % of DP's SoC-corrected fuel economy, "
               f"{min(above_rule):.1f}-{max(above_rule):.1f} points above the rule; its Eq. 10 cost "
               f"{min(cost_over):.0f}-{max(cost_over):.0f} % above DP's.")
    return Made((ev_command, sim_command), "\n".join(rows) + "\n\n" + reading)


def ecms_k_p(runs: Runs) -> Made:
    """docs/controllers.md: ECMS's feedback gain k_p: % of DP / lowest SoC / Eq. 10 cost."""
    ev_command, evals = _grid_sweep(runs, "eval", "eval.ecms.k_p", KP_VALUES, KP_CYCLES, "eval.plots=false")
    sim_command, sims = _grid_sweep(runs, "simulate", "ecms.k_p", KP_VALUES, KP_CYCLES, "controller=ecms",
                                    "plots=false")
    rows = ["| k_p | " + " | ".join(KP_CYCLES) + " |", "|---|" + "---|" * len(KP_CYCLES)]
    for k in KP_VALUES:
        cells = [f"{evals[(k, c)]['methods']['ecms']['pct_of_dp']:.2f} / {sims[(k, c)]['soc_min']:.3f} / "
                 f"{evals[(k, c)]['methods']['ecms']['cost_total']:.0f}" for c in KP_CYCLES]
        rows.append(f"| {k} | " + " | ".join(cells) + " |")
    return Made((ev_command, sim_command), "\n".join(rows))


def ecms_grid_step(runs: Runs) -> Made:
    """docs/controllers.md: ECMS's candidate grid step: % of DP."""
    command, evals = _grid_sweep(runs, "eval", "eval.ecms.grid_step_w", GRID_STEPS_W, GRID_CYCLES,
                                   "eval.plots=false")
    rows = ["| Δ W | " + " | ".join(GRID_CYCLES) + " |", "|---|" + "---|" * len(GRID_CYCLES)]
    for w in GRID_STEPS_W:
        rows.append(f"| {w} | " + " | ".join(f"{evals[(w, c)]['methods']['ecms']['pct_of_dp']:.2f}"
                                              for c in GRID_CYCLES) + " |")
    return Made((command,), "\n".join(rows))


# ---- what a stage writes --------------------------------------------------------------------------------

def _listing(folder: Path) -> str:
    """The files under `folder`, relative, sorted; a folder of many files as `NAME/ (N files)`."""
    out = []
    for path in sorted(folder.iterdir()):
        if path.is_dir() and len(list(path.iterdir())) > 5:
            out.append(f"`{path.name}/` ({len(list(path.iterdir()))} files)")
        elif path.is_dir():
            out += [f"`{p.relative_to(folder)}`" for p in sorted(path.rglob("*")) if p.is_file()]
        else:
            out.append(f"`{path.name}`")
    return ", ".join(out)


def dp_files(runs: Runs) -> Made:
    """docs/dp.md: the files of a `hev dp` run directory and the keys of its summary.json."""
    done = runs.hev("dp", "cycle=udds", "dp.progress=false", *UNTRACKED, "hydra.run.dir=dp_files")
    keys = ", ".join(f"`{k}`" for k in runs.summary("dp_files"))
    return Made((done.command,), f"Run directory: {_listing(runs.scratch / 'dp_files')}.\n\n`summary.json` keys: {keys}.")


def ingest_files(runs: Runs) -> Made:
    """docs/ingest.md: the files `hev ingest` writes (output folder and run directory), summary keys."""
    command, summary, catalog_dir = _ingest(runs)
    keys = ", ".join(f"`{k}`" for k in summary)
    return Made((command,), f"Output folder: {_listing(catalog_dir)}.\n\nRun directory: "
                            f"{_listing(runs.scratch / 'ingest')}.\n\n`summary.json` keys: {keys}.")


def advisor_udds(runs: Runs) -> Made:
    """docs/vehicles.md: the rule baseline on UDDS with the ADVISOR Prius, beside the default vehicle."""
    vehicles = ("prius_jpn_advisor", "prius")
    args = ("simulate", "-m", f"vehicle={','.join(vehicles)}", "cycle=udds", "plots=false", *UNTRACKED,
            "hydra/launcher=basic")
    folder = scratch_folder(args)
    done = runs.hev(*args, f"hydra.sweep.dir={folder}")
    adv, ths = (runs.summary(f"{folder}/{i}") for i in range(len(vehicles)))
    for s, name in ((adv, vehicles[0]), (ths, vehicles[1])):
        if s.get("controller") != "rule" or s.get("cycle") != "udds":
            raise HevError(f"{folder}: the {name} job is not the rule on UDDS ({s.get('controller')}, {s.get('cycle')})")
    return Made((done.command,), (
        f"UDDS, {adv['distance_km']:.2f} km: **{adv['fuel_g']:.1f} g, {adv['fuel_l_per_100km']:.3f} L/100 km "
        f"({adv['mpg']:.1f} mpg), SoC 0.600 → {adv['soc_final']:.3f}**; the THS-II default with the same "
        f"controller: {ths['fuel_g']:.1f} g, {ths['fuel_l_per_100km']:.3f} L/100 km, SoC → {ths['soc_final']:.3f}."))
