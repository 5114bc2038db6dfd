"""Read every finished job of a reproduce plan into `results.json`'s dict.

Contract (issue 11): `{"methods": {NAME: {pct_of_dp, soc_final, cost_total, train_wall_s, ...}},
"peers": {...}, "multi_trip": {...}}`, plus `cycles` (the same per evaluation cycle), `ablations`,
`sensitivity`, `cut` (what the profile leaves out) and the run's provenance. A method's figures are
the mean over seeds with `spread` = [min, max] and `per_seed`; NAME is the agent for our default
budget (experiment=demo), `AGENT@paper` for the seed's settings, the baseline's name for dp / rule /
ecms. `cost_vs_dp_pct` = 100 * (Eq. 10 cost / DP's - 1) on the same cycle.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hevems_cli.metrics import finite_or_none
from hevems_cli.reproduce.plan import STEP_FILE, Step

KEYS = ("pct_of_dp", "soc_final", "cost_total", "cost_vs_dp_pct", "train_wall_s", "fuel_l_per_100km",
        "fuel_corrected_l_per_100km", "fuel_g", "fuel_corrected_g", "engine_bsfc_mean_gpkwh", "episodes")


def read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return {}


def aggregate(rows: list[dict], keys=KEYS) -> dict:
    """Mean of each key over rows (seeds), `spread` [min, max], `per_seed`, `n_seeds`."""
    out: dict = {"n_seeds": len(rows), "spread": {}, "per_seed": {}}
    for k in keys:
        vals = [v for v in (finite_or_none(r.get(k)) for r in rows) if v is not None]
        out[k] = float(np.mean(vals)) if vals else None
        if len(vals) > 1:
            out["spread"][k] = [float(min(vals)), float(max(vals))]
    for r in rows:
        if r.get("seed") is not None:
            out["per_seed"][str(r["seed"])] = {k: r.get(k) for k in keys if r.get(k) is not None}
    return out


def method_name(labels: dict) -> str:
    budget = labels.get("budget", "demo")
    name = labels["agent"] if budget == "demo" else f"{labels['agent']}@{budget}"
    return f"{name}-{labels['variant']}" if labels.get("variant") else name


def _train_jobs(steps: list[Step]) -> dict[str, dict]:
    """Policy folder (resolved) -> the train job's labels and summary."""
    out = {}
    for s in steps:
        if s.stage != "train":
            continue
        for j in s.jobs:
            summ = read_json(j.dir / "summary.json")
            out[str((j.dir / "policy").resolve())] = {"labels": {**j.labels, "part": s.part}, "summary": summ,
                                                      "dir": str(j.dir), "step": s.name}
    return out


def eval_rows(job_dir: Path, trains: dict[str, dict]) -> list[dict]:
    """One row per method of an eval job: its figures, the train labels of a policy, `cost_vs_dp_pct`."""
    summ = read_json(job_dir / "summary.json")
    methods = summ.get("methods", {})
    dp_cost = finite_or_none(methods.get("dp", {}).get("cost_total"))
    rows = []
    for name, m in methods.items():
        row = {k: m.get(k) for k in KEYS if k in m}
        row.update({"method_key": name, "cycle": summ.get("cycle"), "trajectory": str(job_dir / "trajectories" /
                                                                                      f"{name}.parquet")})
        cost = finite_or_none(m.get("cost_total"))
        row["cost_vs_dp_pct"] = 100.0 * (cost / dp_cost - 1.0) if cost is not None and dp_cost else None
        if m.get("kind") == "policy":
            t = trains.get(str(Path(m.get("policy", "")).resolve()))
            if t is None:
                continue
            row.update(t["labels"])
            row["name"] = method_name(t["labels"])
            row["train_dir"] = t["dir"]
            row["train_gap_to_dp_pct"] = t["summary"].get("gap_to_dp_pct")
        else:
            row["name"] = name
            row["baseline"] = True
        rows.append(row)
    return rows


def table(rows: list[dict]) -> dict[str, dict]:
    """name -> aggregate over seeds, in the order the rows come (baselines first)."""
    names = list(dict.fromkeys(r["name"] for r in rows))
    out = {}
    for n in names:
        rs = [r for r in rows if r["name"] == n]
        agg = aggregate(rs)
        first = rs[0]
        agg.update({k: first[k] for k in ("agent", "budget", "variant", "train_set") if first.get(k) is not None})
        out[n] = agg
    return out


def _step(steps, name) -> Step | None:
    return next((s for s in steps if s.name == name), None)


def _done_jobs(step: Step | None):
    return [] if step is None else [j for j in step.jobs if (j.dir / "summary.json").exists()]


def _cycles(steps, trains) -> tuple[dict, dict]:
    cycles, rows_by_cycle = {}, {}
    for j in _done_jobs(_step(steps, "eval")):
        rows = eval_rows(j.dir, trains)
        cyc = j.values["cycle"]
        rows_by_cycle[cyc] = rows
        cycles[cyc] = table([r for r in rows if r.get("part", "train") in ("train", None) or r.get("baseline")])
    return cycles, rows_by_cycle


def _multi_trip(steps, trains) -> dict:
    ev = _step(steps, "eval_multitrip")
    if ev is None:
        return {"skipped": "no split (conf/split/) or multi_trip.enabled=false"}
    per_trip: dict[str, dict] = {}
    for j in _done_jobs(ev):
        rows = eval_rows(j.dir, trains)
        keep = [r for r in rows if not r.get("baseline") and r.get("budget") in ("demo", "multitrip")
                and not r.get("variant")]
        for r in keep:
            r["train_set"] = "multi-trip" if r.get("budget") != "demo" else "cycle1"
        trip = j.values["cycle.trip_id"]
        per_trip[trip] = {f"{a}|{ts}": aggregate([r for r in keep if r["agent"] == a and r["train_set"] == ts],
                                                 ("pct_of_dp", "soc_final", "cost_vs_dp_pct"))
                          for a in dict.fromkeys(r["agent"] for r in keep) for ts in ("multi-trip", "cycle1")
                          if any(r["agent"] == a and r["train_set"] == ts for r in keep)}
    summary = {}
    for key in dict.fromkeys(k for v in per_trip.values() for k in v):
        vals = [v[key] for v in per_trip.values() if key in v and v[key]["pct_of_dp"] is not None]
        pct = [v["pct_of_dp"] for v in vals]
        summary[key] = {"trips": len(vals), "pct_of_dp_median": float(np.median(pct)) if pct else None,
                        "pct_of_dp_mean": float(np.mean(pct)) if pct else None,
                        "pct_of_dp_min": float(min(pct)) if pct else None,
                        "soc_final_min": min((v["soc_final"] for v in vals), default=None),
                        "soc_final_max": max((v["soc_final"] for v in vals), default=None),
                        "cost_vs_dp_pct_median": float(np.median([v["cost_vs_dp_pct"] for v in vals])) if vals else None}
    wins = {}
    for a in dict.fromkeys(k.split("|")[0] for k in summary):
        pairs = [(v.get(f"{a}|multi-trip"), v.get(f"{a}|cycle1")) for v in per_trip.values()]
        pairs = [(m["pct_of_dp"], c["pct_of_dp"]) for m, c in pairs if m and c and m["pct_of_dp"] and c["pct_of_dp"]]
        if pairs:
            wins[a] = {"trips_multi_trip_better": int(sum(m > c for m, c in pairs)), "trips": len(pairs),
                       "median_difference_pct_points": float(np.median([m - c for m, c in pairs]))}
    return {"train_trips": ev.labels.get("train_trips", []), "held_out": list(per_trip), "per_trip": per_trip,
            "summary": summary, "multi_trip_vs_cycle1": wins}


def _ablations(rows_table3: list[dict]) -> dict:
    full = [r for r in rows_table3 if r.get("agent") == "ddpg_expert" and r.get("budget") == "demo"
            and not r.get("variant")]
    out = {"full": aggregate(full, ("pct_of_dp", "soc_final", "cost_vs_dp_pct"))} if full else {}
    for v in dict.fromkeys(r["variant"] for r in rows_table3 if r.get("part") == "ablation" and r.get("variant")):
        rs = [r for r in rows_table3 if r.get("part") == "ablation" and r.get("variant") == v]
        out[v] = aggregate(rs, ("pct_of_dp", "soc_final", "cost_vs_dp_pct", "train_wall_s"))
    return out


def _sensitivity(steps, trains) -> dict:
    out = {}
    for j in _done_jobs(_step(steps, "eval_sensitivity")):
        variant = j.values["+sensitivity"]
        rows = eval_rows(j.dir, trains)
        res = {}
        for r in rows:
            if r.get("baseline"):
                res[r["name"]] = {k: r.get(k) for k in ("pct_of_dp", "soc_final", "cost_vs_dp_pct")}
        for r in rows:
            if r.get("baseline") or (r.get("variant") not in (None, variant)):
                continue
            key = f"{r['agent']} trained {'on the variant' if r.get('variant') else 'nominal'}"
            res.setdefault(key, []).append(r)
        out[variant] = {k: (aggregate(v, ("pct_of_dp", "soc_final", "cost_vs_dp_pct")) if isinstance(v, list) else v)
                        for k, v in res.items()}
    return out


def collect(steps: list[Step], out: Path, peers_note: str | None = None) -> tuple[dict, dict]:
    """(results, the eval rows of each cycle of the `eval` step: what the figures draw)."""
    trains = _train_jobs(steps)
    cycles, rows_by_cycle = _cycles(steps, trains)
    first = next(iter(rows_by_cycle), None)
    table3_rows = rows_by_cycle.get(first, [])
    main = [r for r in table3_rows if r.get("baseline") or r.get("part") == "train"]
    peers_step = _step(steps, "peers")
    peers = read_json(peers_step.dir / "summary.json") if peers_step else {}
    if not peers:
        peers = {"skipped": 'pip install -e ".[peers]"' if peers_note else "peers.enabled=false"}
    walls = {}
    for s in steps:
        recs = [read_json(j.dir / STEP_FILE) for j in s.jobs]
        w = [r.get("step_wall_s") for r in recs if r.get("step_wall_s") is not None]
        walls[s.name] = float(max(w)) if w else None
    return {
        "table3_cycle": first,
        "methods": table(main),
        "cycles": cycles,
        "peers": peers,
        "multi_trip": _multi_trip(steps, trains),
        "ablations": _ablations(table3_rows),
        "sensitivity": _sensitivity(steps, trains),
        "step_wall_s": walls,
        "train_runs": {k: {"labels": v["labels"], "dir": v["dir"],
                           "gap_to_dp_pct": v["summary"].get("gap_to_dp_pct"),
                           "train_wall_s": v["summary"].get("train_wall_s"),
                           "episodes": v["summary"].get("episodes")} for k, v in trains.items()},
    }, rows_by_cycle
