"""The fleet table (issue 28 item 4): every method of `hev eval` judged over every trip of a catalog.

Input: the `summary.json` of one `hev eval` per trip. Per method and trip (`trip_rows`): % of DP,
final SoC, SoC_N - SoC_0 and the Eq. 10 cost over DP's on the trip. Over the trips (`fleet_table`):
`hevems_cli.reproduce.collect.judge_over_trips` (the held-out table of `make reproduce`: median and
worst % of DP, shares within +-0.02 of SoC_0 and at cost <= 1.05 x DP, median and worst cost ratio),
plus the final SoC's median and range and how many of the trips the method was trained on
(`seen`: sdp's driver model, a policy's training cycles). `losses`: the trips where a learned policy
(kind "policy") has a lower % of DP, or a higher Eq. 10 cost, than the rule or A-ECMS. `cost`: what the run cost, per trip and
per 1000 steps, and that rate extrapolated to the whole catalog. Markdown in `fleet_markdown`.
"""

from __future__ import annotations

import numpy as np

from hevems_cli.metrics import finite_or_none
from hevems_cli.reproduce.collect import judge_over_trips
from hevems_cli.reproduce.report import over_trips_table

RIVALS = ("rule", "ecms")  # the causal baselines a learned policy must beat (SPEC §5)


def _training_set(m: dict, aliases: dict[str, str]) -> set[str]:
    """The trip ids a policy trained on: its `train_cycle` (a name, a list or a comma list), with
    named trips (cycle1) resolved to their ids."""
    tc = m.get("train_cycle")
    names = tc if isinstance(tc, list) else str(tc or "").replace(";", ",").split(",")
    names = [str(n).strip() for n in names if str(n).strip()]
    return {aliases.get(n, n) for n in names}


def trip_rows(trip: str, summary: dict, aliases: dict[str, str] | None = None) -> dict[str, dict]:
    """Method -> its figures on `trip` from that trip's eval summary."""
    aliases = aliases or {}
    methods = summary.get("methods", {})
    soc0 = finite_or_none(summary.get("soc_initial"))
    dp_cost = finite_or_none(methods.get("dp", {}).get("cost_total"))
    out = {}
    for name, m in methods.items():
        soc, cost = finite_or_none(m.get("soc_final")), finite_or_none(m.get("cost_total"))
        seen = bool(m.get("sdp_trained_on_cycle")) or (m.get("kind") == "policy" and trip in _training_set(m, aliases))
        out[name] = {"kind": m.get("kind"), "pct_of_dp": finite_or_none(m.get("pct_of_dp")), "soc_final": soc,
                     "soc_dev": None if soc is None or soc0 is None else soc - soc0,
                     "cost_ratio": cost / dp_cost if cost is not None and dp_cost else None,
                     "seen": seen, "policy": m.get("policy")}
    return out


def fleet_table(per_trip: dict[str, dict[str, dict]]) -> dict[str, dict]:
    """Method -> `judge_over_trips` over the trips it ran on, with `soc_final_median/min/max`,
    `trips_seen` and `kind`; methods in the order they first appear."""
    names = list(dict.fromkeys(n for rows in per_trip.values() for n in rows))
    out = {}
    for name in names:
        trips = {t: [rows[name]] for t, rows in per_trip.items() if name in rows}
        judged = judge_over_trips(trips)
        socs = [r[0]["soc_final"] for r in trips.values() if r[0]["soc_final"] is not None]
        first = next(iter(trips.values()))[0]
        judged.update({"kind": first["kind"], "policy": first.get("policy"),
                       "trips_seen": int(sum(r[0]["seen"] for r in trips.values())),
                       "soc_final_median": float(np.median(socs)) if socs else None,
                       "soc_final_min": min(socs, default=None), "soc_final_max": max(socs, default=None)})
        out[name] = judged
    return out


def _beaten_by(r: dict, rows: dict, key: str, rivals, lower_is_better: bool) -> list[str]:
    out = []
    for b in rivals:
        if b in rows and None not in (r[key], rows[b][key]):
            if (r[key] > rows[b][key]) if lower_is_better else (r[key] < rows[b][key]):
                out.append(b)
    return out


def losses(per_trip: dict[str, dict[str, dict]], rivals=RIVALS) -> list[dict]:
    """One row per (trip, learned policy) that does worse than a rival on that trip: `loses_to` the
    rivals with a higher % of DP, `loses_by_cost_to` those with a lower Eq. 10 cost ratio (either
    makes a row), the figures of both."""
    out = []
    for trip, rows in per_trip.items():
        for name, r in rows.items():
            if r["kind"] != "policy":
                continue
            beaten = _beaten_by(r, rows, "pct_of_dp", rivals, lower_is_better=False)
            by_cost = _beaten_by(r, rows, "cost_ratio", rivals, lower_is_better=True)
            if not beaten and not by_cost:
                continue
            out.append({"trip": trip, "method": name, "pct_of_dp": r["pct_of_dp"], "soc_final": r["soc_final"],
                        "cost_ratio": r["cost_ratio"], "loses_to": beaten, "loses_by_cost_to": by_cost,
                        "seen": r["seen"],
                        **{f"{b}_pct_of_dp": rows[b]["pct_of_dp"] for b in rivals if b in rows},
                        **{f"{b}_cost_ratio": rows[b]["cost_ratio"] for b in rivals if b in rows}})
    return out


def loss_counts(per_trip: dict[str, dict[str, dict]], rows: list[dict], rivals=RIVALS) -> dict[str, dict]:
    """Learned policy -> trips it ran on, how many it loses to each rival by % of DP (`RIVAL`, `any`)
    and by Eq. 10 cost (`RIVAL_cost`, `any_cost`)."""
    out = {}
    for name in dict.fromkeys(n for r in per_trip.values() for n, m in r.items() if m["kind"] == "policy"):
        mine = [r for r in rows if r["method"] == name]
        out[name] = {"trips": sum(name in r for r in per_trip.values()),
                     **{b: sum(b in r["loses_to"] for r in mine) for b in rivals},
                     "any": sum(bool(r["loses_to"]) for r in mine),
                     **{f"{b}_cost": sum(b in r["loses_by_cost_to"] for r in mine) for b in rivals},
                     "any_cost": sum(bool(r["loses_by_cost_to"]) for r in mine)}
    return out


def decision_seconds(summary: dict) -> dict[str, float]:
    """Method -> seconds its decisions took on the trip (mean `decision_us` x steps; causal methods
    only: DP has none)."""
    n = int(summary.get("steps") or 0)
    return {k: float(m["decision_us"]) * n / 1e6 for k, m in summary.get("methods", {}).items()
            if finite_or_none(m.get("decision_us")) is not None}


def cost(trips: dict[str, dict], catalog_steps: int, catalog_trips: int) -> dict:
    """What the evaluated trips cost (`trips`: id -> {steps, wall_s, dp_solve_s, curve_s}), per
    trip and per 1000 steps, and the same rate times the catalog's steps (an extrapolation)."""
    done = [t for t in trips.values() if t.get("wall_s") is not None]
    steps = sum(int(t["steps"]) for t in done)
    tot = {k: float(sum(t.get(k) or 0.0 for t in done)) for k in ("wall_s", "dp_solve_s", "curve_s")}
    out = {"trips": len(done), "steps": steps, **{f"{k}_total": v for k, v in tot.items()},
           "catalog_trips": catalog_trips, "catalog_steps": catalog_steps}
    if steps:
        for k, v in tot.items():
            out[f"{k}_per_1000_steps"] = 1000.0 * v / steps
            out[f"{k}_catalog_estimate"] = v * catalog_steps / steps
    methods = list(dict.fromkeys(n for t in done for n in t.get("method_s") or {}))
    out["method_s_per_1000_steps"] = {n: 1000.0 * sum((t.get("method_s") or {}).get(n, 0.0) for t in done) / steps
                                      for n in methods} if steps else {}
    return out


def _f(x, fmt="{:.1f}") -> str:
    return "-" if x is None else fmt.format(x)


def _soc_lines(table: dict[str, dict]) -> list[str]:
    lines = ["| method | kind | final SoC median | min | max | trips it was trained on | policy |",
             "|---|---|---:|---:|---:|---:|---|"]
    for name, m in table.items():
        lines.append(f"| {name} | {m['kind']} | {_f(m['soc_final_median'], '{:.3f}')} | "
                     f"{_f(m['soc_final_min'], '{:.3f}')} | {_f(m['soc_final_max'], '{:.3f}')} | "
                     f"{m['trips_seen']} | {m.get('policy') or ''} |")
    return lines


def _loss_lines(per_trip: dict, rows: list[dict], rivals=RIVALS) -> list[str]:
    counts = loss_counts(per_trip, rows, rivals)
    if not counts:
        return ["No learned policy was evaluated (baselines only)."]
    def against(c: dict, suffix: str) -> str:
        return " / ".join(f"{b} on {c[b + suffix]}" for b in rivals)

    lines = [f"- {n}, of {c['trips']} trips: lower % of DP than {against(c, '')} (either: {c['any']}); "
             f"higher Eq. 10 cost than {against(c, '_cost')} (either: {c['any_cost']})." for n, c in counts.items()]
    if not rows:
        return lines
    head = " | ".join(f"{b} % of DP" for b in rivals) + " | " + " | ".join(f"{b} cost / DP" for b in rivals)
    lines += ["", f"| trip | policy | % of DP | {head} | cost / DP | loses to (% of DP) | loses to (cost) | "
              "trained on it |", "|---|---|---:|" + "---:|" * (2 * len(rivals)) + "---:|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["method"], r["pct_of_dp"])):
        figs = " | ".join(_f(r.get(f"{b}_pct_of_dp"), "{:.2f}") for b in rivals) + " | " + \
            " | ".join(_f(r.get(f"{b}_cost_ratio"), "{:.3f}") for b in rivals)
        lines.append(f"| {r['trip']} | {r['method']} | {r['pct_of_dp']:.2f} | {figs} | {_f(r['cost_ratio'], '{:.3f}')} | "
                     f"{', '.join(r['loses_to']) or '-'} | {', '.join(r['loses_by_cost_to']) or '-'} | "
                     f"{'yes' if r['seen'] else ''} |")
    return lines


def _cost_lines(c: dict) -> list[str]:
    if not c.get("steps"):
        return ["No trip finished."]
    lines = [f"{c['trips']} trips, {c['steps']} steps (1 s each) evaluated: `hev eval` wall (inside the stage, "
             f"summed over trips) {c['wall_s_total']:.0f} s, of which DP's solve {c['dp_solve_s_total']:.0f} s and "
             f"its fuel-final-SoC curve {c['curve_s_total']:.0f} s; per 1000 steps {c['wall_s_per_1000_steps']:.1f} s "
             f"(DP {c['dp_solve_s_per_1000_steps']:.1f} s, curve {c['curve_s_per_1000_steps']:.1f} s)."]
    per = c.get("method_s_per_1000_steps") or {}
    if per:
        lines.append("Decisions of each causal method per 1000 steps (mean decision time x steps, inside the "
                     "stage time): " + ", ".join(f"{n} {v:.1f} s" for n, v in per.items()) + ".")
    if c["catalog_steps"] > c["steps"]:
        lines.append(f"Extrapolated at that rate to the catalog's {c['catalog_trips']} trips ({c['catalog_steps']} "
                     f"steps): {c['wall_s_catalog_estimate'] / 60:.0f} min of stage time (an estimate, not measured).")
    return lines


def fleet_markdown(doc: dict) -> str:
    """fleet.md from fleet.json's dict (`doc`: catalog, command, table, per_trip, losses, failed, cost)."""
    per_trip, table = doc["per_trip"], doc["table"]
    tol, bound = doc["soc_tol"], doc["cost_bound"]
    lines = [f"# Fleet: every method on the trips of {doc['catalog']}", "",
             f"`{doc['command']}`: {len(per_trip)} trips evaluated of {doc['catalog_trips']} in the catalog "
             f"({len(doc['failed'])} failed), wall {doc['wall_s'] / 60:.1f} min. One `hev eval` per trip "
             "(docs/eval.md); the methods are deterministic, one run a trip. Bounds: SoC_N within "
             f"+-{tol:g} of SoC_0; Eq. 10 cost <= {bound:g} x DP's on the trip. % of DP: DP-curve SoC-corrected "
             "(docs/eval.md). 'targets met': issue 26's (>= 90 % of the trips within the SoC bound, >= 80 % "
             "within the cost bound).", "", "## Summary per method", "",
             *over_trips_table(table, tol, bound), "", *_soc_lines(table), "",
             "## Where a learned policy loses to the rule or to A-ECMS", "",
             "A row for each trip where a learned policy has a lower % of DP (the seed's fuel-economy measure, "
             "SoC-corrected) or a higher Eq. 10 cost (fuel plus the SoC-deviation penalty along the trip, the "
             "objective DP and the agents minimise; no correction needed) than the rule or A-ECMS.", "",
             *_loss_lines(per_trip, doc["losses"]), "", "## Cost", "", *_cost_lines(doc["cost"]), ""]
    if doc["failed"]:
        lines += ["## Trips that failed", "", *[f"- {t}: {why}" for t, why in doc["failed"].items()], ""]
    lines += ["Figure: fleet.png (% of DP and final SoC per method over the trips).", ""]
    return "\n".join(lines)
