"""`hev experiment humanlike [--out DIR] [KEY=VALUE ...]`: does a driver's own history help? For
each held-out household with enough trips, the SDP from its own earlier trips against the SDP from
every other household's trips, both run causally on its later trips and judged against DP
(docs/sdp.md, "Human-like"; the choices: `hevems_cli.evaluation.households`).

Writes OUT/humanlike.json (config, splits, per-trip rows, household table, overall), OUT/humanlike.md
(the tables) and OUT/humanlike.png (own minus others per household, trips as points); last, when
every half asked for has run, OUT/summary.json (the tables without the per-trip rows: what
`hev experiment reproduce` reads, and its sign that the step finished). One progress
line per unit (a driver model + SDP solve, or a judged trip) with the elapsed time and an ETA from
the units done so far; also in OUT/humanlike.log.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from omegaconf import OmegaConf

from hevems_cli.errors import HevError
from hevems_cli.evaluation import households as hl
from hevems_cli.evaluation.household_run import Progress, plan, run_household, split_file
from hevems_cli.io import write_json_atomic
from hevems_cli.model.build import build_powertrain


def load_config(overrides: list[str]) -> hl.HumanlikeConfig:
    """The config with `overrides`; DP's own progress bars off (this stage prints one line a unit)."""
    base = OmegaConf.structured(hl.HumanlikeConfig)
    try:
        cfg = OmegaConf.to_object(OmegaConf.merge(base, OmegaConf.from_dotlist(list(overrides))))
    except Exception as exc:  # omegaconf's ConfigKeyError / ValidationError: one line
        raise HevError(f"hev experiment humanlike: {str(exc).splitlines()[0]}") from exc
    cfg.eval.dp.progress = False
    return cfg


def _agent_part(cfg, splits, rows: list[dict], out: Path) -> tuple[dict, str, list[Path]]:
    """The agent half's json node, markdown section and figure (empty without agent rows)."""
    from hevems_cli.evaluation.household_figure import plot_household_differences  # matplotlib only here

    if not rows:
        return {}, "", []
    table = hl.household_table(rows)
    summary = hl.overall(table, rows)
    md = (f"\n## Agent: {cfg.agent}, {cfg.agent_episodes} episodes, seed {cfg.agent_seed} (own earlier trips vs "
          f"the split's train trips)\n\nOwn minus others, % of DP: mean over households "
          f"{summary['diff_pct_of_dp_mean']:+.2f} points ({summary['diff_pct_of_dp_min']:+.2f} to "
          f"{summary['diff_pct_of_dp_max']:+.2f}); own better in {summary['households_own_better']} of "
          f"{summary['households']} households, {summary['trips_own_better']} of {summary['trips']} trips.\n\n"
          + hl.markdown_table(table, {s.household: s for s in splits}) + "\n" + hl.markdown_trips(rows))
    fig = plot_household_differences(rows, table, out / "humanlike_agent.png",
                                     f"{cfg.agent} from the household's own earlier trips minus from the split's "
                                     "train trips, on its later trips (up = own better; right axis inverted)")
    return {"overall": summary, "households": table, "trips": rows}, md, [fig]


def write_outputs(cfg, out: Path, splits, skipped, rows: list[dict], command: str, wall_s: float,
                  agent_rows: list[dict] | None = None) -> list[Path]:
    from hevems_cli.evaluation.household_figure import plot_household_differences  # matplotlib only here

    table = hl.household_table(rows)
    summary = hl.overall(table, rows)
    agent, agent_md, agent_figs = _agent_part(cfg, splits, agent_rows or [], out)
    doc = {"command": command, "config": OmegaConf.to_container(OmegaConf.structured(cfg)), "wall_s": wall_s,
           "overall": summary, "households": table, "trips": rows, "skipped": skipped, "agent": agent,
           "splits": [{"household": s.household, "earlier": list(s.earlier), "later": list(s.later),
                       "others": list(s.others)} for s in splits]}
    paths = [write_json_atomic(out / "humanlike.json", doc)]
    md = out / "humanlike.md"
    tmp = md.with_name(".humanlike.md.tmp")
    tmp.write_text(hl.markdown_report(table, rows, splits, skipped, summary, command) + agent_md)
    tmp.replace(md)
    paths.append(md)
    paths.append(plot_household_differences(rows, table, out / "humanlike.png"))
    return paths + agent_figs


def _parse(argv):
    ap = argparse.ArgumentParser(prog="hev experiment humanlike", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=None, help="output folder (default: the config's `out`, outputs/humanlike)")
    ap.add_argument("--plan-only", action="store_true", help="print the splits, run nothing")
    ap.add_argument("overrides", nargs="*", help="HumanlikeConfig keys, KEY=VALUE (e.g. households=[4116813])")
    return ap.parse_args(argv)


def _log_to(path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    f = path.open("a", buffering=1)

    def log(msg: str = "") -> None:
        print(msg, flush=True)
        f.write(msg + "\n")

    return log


def main(argv: list[str] | None = None) -> int:
    a = _parse(argv if argv is not None else sys.argv[1:])
    command = " ".join(["hev experiment humanlike", *(argv or [])])
    try:
        cfg = load_config(a.overrides)
        splits, skipped = plan(cfg)
    except HevError as exc:
        print(f"hev experiment humanlike: error: {exc}", file=sys.stderr)
        return 2
    out = Path(a.out or cfg.out)
    log = _log_to(out / "humanlike.log")
    log(f"{command} ({time.strftime('%Y-%m-%d %H:%M:%S %Z')}): {len(splits)} households, others={cfg.others}")
    for s in splits:
        log(f"  {s.household}: {len(s.earlier)} earlier, {len(s.later)} later, {len(s.others)} others' trips")
    for h, why in skipped.items():
        log(f"  {h}: skipped ({why})")
    if a.plan_only or not splits:
        return 0
    t0 = time.perf_counter()
    units = [k for s in splits for k in ("own", "others", *["trip"] * len(s.later))]
    if cfg.agent:
        units += ["agent_train"] * (1 + len(splits)) + ["agent_trip"] * sum(len(s.later) for s in splits)
    prog = Progress(units, log)
    pt = build_powertrain(cfg.vehicle)
    rows = [r for s in splits for r in run_household(cfg, pt, s, prog)]
    for p in write_outputs(cfg, out, splits, skipped, rows, command, time.perf_counter() - t0):
        log(f"wrote {p}")
    log(Path(out / "humanlike.md").read_text().split("\n## Per trip")[0])
    if cfg.agent:
        from hevems_pipelines.humanlike_agent import run_agents

        train = [str(t) for t in split_file(cfg).get("train") or []]
        agent_rows = run_agents(cfg, pt, splits, train, out, prog)
        for p in write_outputs(cfg, out, splits, skipped, rows, command, time.perf_counter() - t0, agent_rows):
            log(f"wrote {p}")
        log(Path(out / "humanlike.md").read_text().split("\n## Agent")[1].split("\n| household | later")[0])
    log(f"wrote {write_json_atomic(out / 'summary.json', hl.summary_doc(json.loads((out / 'humanlike.json').read_text())))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
