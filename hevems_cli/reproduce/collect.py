"""Read every finished job of a reproduce plan into `results.json`'s dict.

Contract (issue 11): `{"methods": {NAME: {pct_of_dp, soc_final, cost_total, train_wall_s, ...}},
"peers": {...}, "multi_trip": {...}}`, plus `cycles` (the same per evaluation cycle), `over_trips`
(every method judged over the held-out trips x seeds: `over_trips`), `ablations`, `sensitivity`,
`cut` (what the profile leaves out) and the run's provenance. A method's figures are the mean over
seeds with `spread` = [min, max] and `per_seed`; NAME is the agent for our default budget
(experiment=demo), `AGENT+EXPERT` for an extra expert (`experts`), `AGENT@paper` for the seed's
settings, the baseline's name for dp / rule / ecms / sdp. `cost_vs_dp_pct` = 100 * (Eq. 10 cost /
DP's - 1) on the same cycle.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hevems_cli.metrics import CHARGE_SUSTAINING_SOC, finite_or_none
from hevems_cli.reproduce.plan import STEP_FILE, Step

# issue 26 item 5: a causal controller judged over trips ends within +-SOC_TOL of SoC_0 on at least
# SOC_SHARE of the runs and at Eq. 10 cost <= COST_BOUND x DP's on at least COST_SHARE
SOC_TOL, COST_BOUND, SOC_SHARE, COST_SHARE = CHARGE_SUSTAINING_SOC, 1.05, 0.9, 0.8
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


def agent_key(labels: dict) -> str:
    """The agent, with `+EXPERT` when it was trained with an extra expert (`experts`)."""
    return labels["agent"] + (f"+{labels['expert']}" if labels.get("expert") else "")


def method_name(labels: dict) -> str:
    budget = labels.get("budget", "demo")
    name = agent_key(labels) if budget == "demo" else f"{agent_key(labels)}@{budget}"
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
        for r in keep:
            r["agent_key"] = agent_key(r)
        per_trip[trip] = {f"{a}|{ts}": aggregate([r for r in keep if r["agent_key"] == a and r["train_set"] == ts],
                                                 ("pct_of_dp", "soc_final", "cost_vs_dp_pct"))
                          for a in dict.fromkeys(r["agent_key"] for r in keep) for ts in ("multi-trip", "cycle1")
                          if any(r["agent_key"] == a and r["train_set"] == ts for r in keep)}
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


def _trip_runs(steps, trains) -> dict[str, dict[str, list[dict]]]:
    """Method -> held-out trip -> its runs (one per seed; one for a baseline, deterministic):
    % of DP, SoC_N - SoC_0 and the Eq. 10 cost over DP's. Methods named as in the multi-trip table
    (`AGENT / TRAINING SET`), baselines by their name."""
    per: dict[str, dict[str, list[dict]]] = {}
    for j in _done_jobs(_step(steps, "eval_multitrip")):
        soc0 = finite_or_none(read_json(j.dir / "summary.json").get("soc_initial"))
        for r in eval_rows(j.dir, trains):
            if r.get("variant") or (not r.get("baseline") and r.get("budget") not in ("demo", "multitrip")):
                continue
            name = r["name"] if r.get("baseline") else \
                f"{agent_key(r)} / {'cycle1' if r.get('budget') == 'demo' else 'multi-trip'}"
            soc, cost = finite_or_none(r.get("soc_final")), finite_or_none(r.get("cost_vs_dp_pct"))
            per.setdefault(name, {}).setdefault(j.values["cycle.trip_id"], []).append({
                "pct_of_dp": finite_or_none(r.get("pct_of_dp")),
                "soc_dev": None if soc is None or soc0 is None else soc - soc0,
                "cost_ratio": None if cost is None else 1.0 + cost / 100.0})
    return per


def judge_over_trips(trips: dict[str, list[dict]]) -> dict:
    """Shares over the runs (within +-SOC_TOL of SoC_0, cost <= COST_BOUND x DP's, both), and the
    median and worst trip of % of DP and of the cost ratio (a trip's figure: the mean over its runs)."""
    runs = [r for rs in trips.values() for r in rs]
    soc_ok = [r["soc_dev"] is not None and abs(r["soc_dev"]) <= SOC_TOL + 1e-12 for r in runs]
    cost_ok = [r["cost_ratio"] is not None and r["cost_ratio"] <= COST_BOUND + 1e-12 for r in runs]

    def per_trip(key):
        return [float(np.mean(v)) for v in ([r[key] for r in rs if r[key] is not None] for rs in trips.values()) if v]

    pct, ratio = per_trip("pct_of_dp"), per_trip("cost_ratio")
    n = max(1, len(runs))
    out = {"trips": len(trips), "runs": len(runs), "soc_within": int(sum(soc_ok)), "cost_within": int(sum(cost_ok)),
           "both_within": int(sum(a and b for a, b in zip(soc_ok, cost_ok, strict=True))),
           "pct_of_dp_median": float(np.median(pct)) if pct else None, "pct_of_dp_worst": min(pct, default=None),
           "cost_ratio_median": float(np.median(ratio)) if ratio else None,
           "cost_ratio_worst": max(ratio, default=None)}
    out.update({"soc_share": out["soc_within"] / n, "cost_share": out["cost_within"] / n,
                "both_share": out["both_within"] / n})
    out["meets_targets"] = bool(runs) and out["soc_share"] >= SOC_SHARE and out["cost_share"] >= COST_SHARE
    return out


def over_trips(steps, trains) -> dict:
    """Every method of the held-out evaluation judged over its trips x seeds (`judge_over_trips`)."""
    per = _trip_runs(steps, trains)
    if not per:
        return {}
    return {"soc_tol": SOC_TOL, "cost_bound": COST_BOUND, "soc_share_target": SOC_SHARE,
            "cost_share_target": COST_SHARE, "methods": {k: judge_over_trips(v) for k, v in per.items()}}


def _ablations(rows_table3: list[dict]) -> dict:
    full = [r for r in rows_table3 if r.get("agent") == "ddpg_expert" and r.get("budget") == "demo"
            and not r.get("variant") and not r.get("expert")]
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
    hl_step = _step(steps, "humanlike")
    humanlike = (read_json(hl_step.dir / "summary.json") if hl_step else {}) or {"skipped": "humanlike.enabled=false"}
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
        "humanlike": humanlike,
        "multi_trip": _multi_trip(steps, trains),
        "over_trips": over_trips(steps, trains),
        "ablations": _ablations(table3_rows),
        "sensitivity": _sensitivity(steps, trains),
        "step_wall_s": walls,
        "train_runs": {k: {"labels": v["labels"], "dir": v["dir"],
                           "gap_to_dp_pct": v["summary"].get("gap_to_dp_pct"),
                           "train_wall_s": v["summary"].get("train_wall_s"),
                           "episodes": v["summary"].get("episodes")} for k, v in trains.items()},
    }, rows_by_cycle
