"""Human-like, as the seed means it (issue 26 item 4): for each held-out household, a driver model
and SDP estimated from its own earlier trips, judged on its later trips, against the same estimated
from every other household's trips (docs/sdp.md, "Human-like").

This module holds the experiment's choices and its bookkeeping: which trips each side gets, and the
table built from the per-trip figures (`hevems_cli.evaluation.household_judge` computes those;
`hevems_cli.evaluation.household_run` runs it for the stage `hevems_pipelines.humanlike`).

- Household: the CMAP vehicle id is HOUSEHOLD_N (conf/split/leave_vehicles_out.yaml), so the
  household is the id's part before the first '_'; both cars of a household are one household.
- Earlier / later: the household's trips sorted by `start_time` (then trip id); the first
  floor(n / 2) are "earlier" (the driver model's data), the rest "later" (judged). Every earlier
  trip starts no later than every later one. A household needs `min_earlier` earlier and
  `min_later` later trips (default 2 and 2, so at least 4 trips).
- Others: `others=all` (default): every trip of the catalog's `sources` (default CMAP only) not of
  this household; `others=train`: the split's `train` list (which holds no held-out household).
  The 10 Hz CAN logs (source can10hz, vehicles SYN01-03) are left out by default: they are
  re-recordings of CMAP trips (same start times and durations as trips of 4115957, 4116361 and
  4112082), so with them a household's own trips would leak into "others".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from hevems_cli.configs.common import ProblemConfig, VehicleConfig
from hevems_cli.configs.eval import EvalOptions
from hevems_cli.configs.sdp import DriverConfig, SDPGridConfig
from hevems_cli.errors import HevError

SIDES = ("own", "others")
METRICS = ("pct_of_dp", "cost_ratio", "soc_final")  # per trip and side, see `hevems_cli.evaluation.household_judge`
# per household and side, copied from its trip rows when there (the stage adds them: the SDP's solve)
SOLUTION_KEYS = ("data_steps", "sweeps", "bound_g", "residual_g", "converged", "expected_steps_max")


@dataclass
class HumanlikeConfig:
    """`hev experiment humanlike KEY=VALUE ...` (every default here; docs/sdp.md)."""

    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    problem: ProblemConfig = field(default_factory=ProblemConfig)
    driver: DriverConfig = field(default_factory=DriverConfig)  # grid and smoothing; its trips unused
    sdp: SDPGridConfig = field(default_factory=SDPGridConfig)  # `hev sdp`'s grids and settings
    eval: EvalOptions = field(default_factory=EvalOptions)  # DP's grid and its fuel-final-SoC curve
    split: str = "leave_vehicles_out"  # conf/split/NAME.yaml: held_out_households (and train)
    households: list[str] = field(default_factory=list)  # empty: the split's held_out_households
    sources: list[str] = field(default_factory=lambda: ["cmap"])  # catalog sources trips come from
    min_earlier: int = 2
    min_later: int = 2
    others: str = "all"  # all | train (module docstring)
    # the agent half (empty: the SDP only): `hev train agent=AGENT` on the own earlier trips vs on the
    # split's `train` trips (not every other household's: DP experts for ~140 trips), each with
    # agent_episodes episodes at seed agent_seed, judged on the later trips like the SDPs
    agent: str = ""
    agent_episodes: int = 16
    agent_seed: int = 0
    out: str = "outputs/humanlike"


@dataclass(frozen=True)
class HouseholdSplit:
    household: str
    earlier: tuple[str, ...]  # the own driver model's trips, by start time
    later: tuple[str, ...]  # the judged trips, by start time
    others: tuple[str, ...]  # the others' driver model's trips


def household_of(vehicle_id: str) -> str:
    """The household of a CMAP vehicle id HOUSEHOLD_N (an id without '_' is its own household)."""
    return str(vehicle_id).split("_", 1)[0]


def _trips_by_time(catalog, sources) -> list[tuple[str, str, str]]:
    """(household, start_time, trip_id) of every catalog trip of `sources`, sorted by time then id."""
    rows = [(household_of(r.vehicle_id), str(r.start_time), str(r.trip_id))
            for r in catalog.itertuples(index=False) if str(r.source) in set(sources)]
    return sorted(rows, key=lambda r: (r[1], r[2]))


def split_household(trips: list[tuple[str, str, str]], household: str, min_earlier: int, min_later: int,
                    others: list[str]) -> HouseholdSplit | str:
    """The household's split, or why it has none (too few trips)."""
    own = [tid for hh, _, tid in trips if hh == household]
    n_early = len(own) // 2
    if n_early < min_earlier or len(own) - n_early < min_later:
        return (f"{len(own)} trips: fewer than {min_earlier} earlier + {min_later} later"
                if own else "no trips in the catalog")
    return HouseholdSplit(household, tuple(own[:n_early]), tuple(own[n_early:]), tuple(others))


def split_households(catalog, cfg: HumanlikeConfig, households: list[str], train: list[str] | None = None
                     ) -> tuple[list[HouseholdSplit], dict[str, str]]:
    """(splits, skipped household -> reason) for `households`, in their order."""
    if cfg.others not in ("all", "train"):
        raise HevError(f"others: '{cfg.others}' is not one of all, train")
    trips = _trips_by_time(catalog, cfg.sources)
    splits, skipped = [], {}
    for hh in households:
        if cfg.others == "all":
            others = [tid for h, _, tid in trips if h != hh]
        else:
            others = [str(t) for t in (train or [])]
        s = split_household(trips, hh, int(cfg.min_earlier), int(cfg.min_later), others)
        if isinstance(s, str):
            skipped[hh] = s
        else:
            splits.append(s)
    return splits, skipped


def check_split(s: HouseholdSplit, start_time: dict[str, str], household: dict[str, str]) -> None:
    """The invariants of a split (raises RuntimeError): no earlier trip starts after a later one;
    no trip of the household among the others; earlier and later disjoint."""
    if s.earlier and s.later and max(start_time[t] for t in s.earlier) > min(start_time[t] for t in s.later):
        raise RuntimeError(f"household {s.household}: an earlier trip starts after a later one")
    if any(household[t] == s.household for t in s.others):
        raise RuntimeError(f"household {s.household}: one of its own trips is among the others")
    if set(s.earlier) & set(s.later):
        raise RuntimeError(f"household {s.household}: a trip is both earlier and later")


def _mean(xs) -> float:
    xs = [float(x) for x in xs if x is not None and math.isfinite(float(x))]
    return sum(xs) / len(xs) if xs else float("nan")


def household_table(trip_rows: list[dict]) -> list[dict]:
    """One row per household (in first-seen order) from the per-trip rows (`judge.judge_trip`'s,
    each with `household`): the mean over its judged trips of each side's metrics, and
    diff_METRIC = own - others (the mean of the per-trip differences), with its min and max."""
    order: list[str] = []
    for r in trip_rows:
        if r["household"] not in order:
            order.append(r["household"])
    table = []
    for hh in order:
        rows = [r for r in trip_rows if r["household"] == hh]
        row = {"household": hh, "trips": len(rows), "steps": sum(int(r["steps"]) for r in rows)}
        for m in METRICS:
            for side in SIDES:
                row[f"{side}_{m}"] = _mean(r[f"{side}_{m}"] for r in rows)
            diffs = [r[f"own_{m}"] - r[f"others_{m}"] for r in rows]
            row[f"diff_{m}"] = _mean(diffs)
            row[f"diff_{m}_min"], row[f"diff_{m}_max"] = min(diffs), max(diffs)
        row["own_better_trips"] = sum(r["own_pct_of_dp"] > r["others_pct_of_dp"] for r in rows)
        row.update({f"{side}_{k}": rows[0][f"{side}_{k}"] for side in SIDES for k in SOLUTION_KEYS
                    if f"{side}_{k}" in rows[0]})
        table.append(row)
    return table


def overall(table: list[dict], trip_rows: list[dict]) -> dict:
    """Across households: the mean and range of the household differences, and over all trips."""
    d = [r["diff_pct_of_dp"] for r in table]
    c = [r["diff_cost_ratio"] for r in table]
    per_trip = [r["own_pct_of_dp"] - r["others_pct_of_dp"] for r in trip_rows]
    return {"households": len(table), "trips": len(trip_rows),
            "diff_pct_of_dp_mean": _mean(d), "diff_pct_of_dp_min": min(d, default=math.nan),
            "diff_pct_of_dp_max": max(d, default=math.nan), "diff_cost_ratio_mean": _mean(c),
            "households_own_better": sum(x > 0 for x in d), "trips_own_better": sum(x > 0 for x in per_trip),
            "diff_pct_of_dp_trip_min": min(per_trip, default=math.nan),
            "diff_pct_of_dp_trip_max": max(per_trip, default=math.nan)}


def _bound(row: dict, side: str) -> str:
    """The SDP's error bound on J (g), flagged when value iteration stopped short of `sdp.tol_g`."""
    if f"{side}_bound_g" not in row:
        return "-"
    return f"{row[f'{side}_bound_g']:.3g}" + ("" if row.get(f"{side}_converged", True) else " (not converged)")


def markdown_table(table: list[dict], splits: dict[str, HouseholdSplit]) -> str:
    """The household table in markdown (% of DP in points, cost ratio to DP, final SoC)."""
    head = ("| household | earlier / later trips | own % of DP | others % of DP | own - others (points) "
            "[min, max over trips] | own cost / DP | others cost / DP | own - others | own SoC_N | "
            "others SoC_N | trips own better | SDP bound own / others g |")
    lines = [head, "|" + "---|" * 12]
    for r in table:
        s = splits[r["household"]]
        lines.append(
            f"| {r['household']} | {len(s.earlier)} / {len(s.later)} | {r['own_pct_of_dp']:.2f} | "
            f"{r['others_pct_of_dp']:.2f} | {r['diff_pct_of_dp']:+.2f} [{r['diff_pct_of_dp_min']:+.2f}, "
            f"{r['diff_pct_of_dp_max']:+.2f}] | {r['own_cost_ratio']:.4f} | {r['others_cost_ratio']:.4f} | "
            f"{r['diff_cost_ratio']:+.4f} | {r['own_soc_final']:.3f} | {r['others_soc_final']:.3f} | "
            f"{r['own_better_trips']} of {r['trips']} | {_bound(r, 'own')} / {_bound(r, 'others')} |")
    return "\n".join(lines) + "\n"


def markdown_trips(trip_rows: list[dict]) -> str:
    """The per-trip rows in markdown."""
    lines = ["| household | later trip | steps | own % of DP | others % of DP | own - others | own cost / DP | "
             "others cost / DP | own SoC_N | others SoC_N |", "|" + "---|" * 10]
    for r in trip_rows:
        lines.append(f"| {r['household']} | {r['trip']} | {r['steps']} | {r['own_pct_of_dp']:.2f} | "
                     f"{r['others_pct_of_dp']:.2f} | {r['own_pct_of_dp'] - r['others_pct_of_dp']:+.2f} | "
                     f"{r['own_cost_ratio']:.4f} | {r['others_cost_ratio']:.4f} | {r['own_soc_final']:.3f} | "
                     f"{r['others_soc_final']:.3f} |")
    return "\n".join(lines) + "\n"


def markdown_report(table: list[dict], trip_rows: list[dict], splits: list[HouseholdSplit],
                    skipped: dict[str, str], summary: dict, command: str) -> str:
    by_name = {s.household: s for s in splits}
    s = summary
    out = ["# Human-like: the SDP from a household's own earlier trips vs from every other household's\n",
           f"`{command}`\n",
           f"{s['households']} households, {s['trips']} judged trips. Own minus others, % of DP: mean over "
           f"households {s['diff_pct_of_dp_mean']:+.2f} points (households {s['diff_pct_of_dp_min']:+.2f} to "
           f"{s['diff_pct_of_dp_max']:+.2f}; trips {s['diff_pct_of_dp_trip_min']:+.2f} to "
           f"{s['diff_pct_of_dp_trip_max']:+.2f}); own better in {s['households_own_better']} of "
           f"{s['households']} households and {s['trips_own_better']} of {s['trips']} trips; cost ratio "
           f"own minus others {s['diff_cost_ratio_mean']:+.4f}.\n",
           markdown_table(table, by_name), "\n## Per trip\n", markdown_trips(trip_rows)]
    if skipped:
        out.append("\nSkipped: " + "; ".join(f"{h} ({why})" for h, why in skipped.items()) + "\n")
    out.append("\n## Splits\n")
    out += [f"- {sp.household}: earlier {', '.join(sp.earlier)}; later {', '.join(sp.later)}; others: "
            f"{len(sp.others)} trips" for sp in splits]
    return "\n".join(out)


def summary_doc(doc: dict) -> dict:
    """The stage's summary.json from its humanlike.json: the overall figures and household tables of
    both halves, each split's trip counts; the per-trip rows and the config stay in humanlike.json."""
    agent = doc.get("agent") or {}
    return {"stage": "humanlike", "command": doc["command"], "wall_s": doc["wall_s"], "overall": doc["overall"],
            "households": doc["households"], "skipped": doc.get("skipped") or {},
            "agent": ({"name": doc["config"].get("agent"), "episodes": doc["config"].get("agent_episodes"),
                       "seed": doc["config"].get("agent_seed"), "overall": agent["overall"],
                       "households": agent["households"]} if agent else {}),
            "splits": [{"household": s["household"], "earlier": len(s["earlier"]), "later": len(s["later"]),
                        "others": len(s["others"])} for s in doc["splits"]]}


def markdown_summary(summary: dict) -> list[str]:
    """The results page's lines for a summary_doc: the verdict line and household table of each half."""
    splits = {s["household"]: HouseholdSplit(s["household"], ("",) * s["earlier"], ("",) * s["later"], ())
              for s in summary["splits"]}

    def half(title: str, ov: dict, table: list[dict]) -> list[str]:
        return [title, "", f"Own minus others, % of DP: mean over households {ov['diff_pct_of_dp_mean']:+.2f} points "
                f"({ov['diff_pct_of_dp_min']:+.2f} to {ov['diff_pct_of_dp_max']:+.2f}); own better in "
                f"{ov['households_own_better']} of {ov['households']} households and {ov['trips_own_better']} of "
                f"{ov['trips']} trips; cost ratio own minus others {ov['diff_cost_ratio_mean']:+.4f}.", "",
                markdown_table(table, splits)]

    lines = half("SDP (`sdp.policy=reminimise`) from the household's own earlier trips vs from every other "
                 "household's:", summary["overall"], summary["households"])
    a = summary.get("agent") or {}
    if a:
        lines += half(f"Agent `{a['name']}` ({a['episodes']} episodes, seed {a['seed']}) trained on the household's "
                      "own earlier trips vs on the split's training trips:",
                      a["overall"], a["households"])
    if summary.get("skipped"):
        lines += ["Skipped: " + "; ".join(f"{h} ({why})" for h, why in summary["skipped"].items())]
    return lines
