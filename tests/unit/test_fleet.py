"""The fleet table (`hevems_cli.evaluation.fleet`) on hand-made per-trip eval summaries, every
figure checked against a hand calculation (the numbers in the comments)."""

from __future__ import annotations

import pytest

from hevems_cli.evaluation import fleet as fl

SOC0 = 0.6
# trip -> method -> (cost_total, pct_of_dp, soc_final); DP's cost is the trip's yardstick
TRIPS = {
    "tripA": {"dp": (100, 100, 0.60), "rule": (110, 95, 0.61), "ecms": (104, 98, 0.59), "pol": (103, 97, 0.625)},
    "tripB": {"dp": (200, 100, 0.60), "rule": (220, 92, 0.60), "ecms": (206, 96, 0.605), "pol": (208, 97, 0.60)},
    "tripC": {"dp": (50, 100, 0.60), "rule": (51, 99, 0.595), "ecms": (60, 90, 0.57), "pol": (55, 93, 0.615)},
}


def _summary(methods: dict) -> dict:
    out = {}
    for name, (cost, pct, soc) in methods.items():
        out[name] = {"kind": "policy" if name == "pol" else name, "cost_total": cost, "pct_of_dp": pct,
                     "soc_final": soc}
        if name == "pol":
            out[name].update({"train_cycle": "cycle1", "policy": "p/policy"})
    return {"soc_initial": SOC0, "methods": out}


@pytest.fixture
def per_trip():
    # the policy trained on cycle1, which is tripB here
    return {t: fl.trip_rows(t, _summary(m), {"cycle1": "tripB"}) for t, m in TRIPS.items()}


def test_rows_per_trip(per_trip):
    r = per_trip["tripC"]["pol"]
    assert r["cost_ratio"] == pytest.approx(55 / 50) and r["soc_dev"] == pytest.approx(0.015)
    assert r["pct_of_dp"] == 93 and r["kind"] == "policy" and not r["seen"]
    assert per_trip["tripB"]["pol"]["seen"] and not per_trip["tripB"]["rule"]["seen"]


def test_summary_row_per_method(per_trip):
    t = fl.fleet_table(per_trip)
    assert list(t) == ["dp", "rule", "ecms", "pol"]
    pol = t["pol"]
    # % of DP 97, 97, 93; cost ratios 1.03, 1.04, 1.10; SoC_N - SoC_0 = +0.025, 0, +0.015
    assert pol["pct_of_dp_median"] == 97 and pol["pct_of_dp_worst"] == 93
    assert pol["cost_ratio_median"] == pytest.approx(1.04) and pol["cost_ratio_worst"] == pytest.approx(1.10)
    assert (pol["soc_within"], pol["cost_within"], pol["both_within"], pol["trips"]) == (2, 2, 1, 3)
    assert pol["soc_final_median"] == pytest.approx(0.615) and pol["trips_seen"] == 1
    ecms = t["ecms"]
    # % of DP 98, 96, 90; ratios 1.04, 1.03, 1.20; deviations -0.01, +0.005, -0.03
    assert (ecms["pct_of_dp_median"], ecms["pct_of_dp_worst"]) == (96, 90)
    assert ecms["cost_ratio_median"] == pytest.approx(1.04)
    assert (ecms["soc_within"], ecms["cost_within"], ecms["both_within"]) == (2, 2, 2)
    assert t["dp"]["cost_ratio_worst"] == 1.0 and t["dp"]["soc_within"] == 3
    md = fl.fleet_markdown({"catalog": "c", "command": "hev experiment fleet", "catalog_trips": 3, "wall_s": 60.0,
                            "soc_tol": 0.02, "cost_bound": 1.05, "per_trip": per_trip, "table": t,
                            "losses": fl.losses(per_trip), "failed": {}, "cost": {}})
    assert "| pol | 3 | 3 | 2/3 (67 %) | 2/3 (67 %) | 1/3 (33 %) | no | 97.00 | 93.00 | 1.040 | 1.100 |" in md
    assert "- pol, of 3 trips: lower % of DP than rule on 1 / ecms on 1 (either: 2); higher Eq. 10 cost than " \
           "rule on 1 / ecms on 1 (either: 2)." in md


def test_losses_to_rule_and_ecms(per_trip):
    rows = fl.losses(per_trip)
    # tripA: 97 < ecms 98 (not by cost: 1.03 < 1.04 and 1.10); tripB: 97 beats 92 and 96 but costs
    # 1.04 > ecms 1.03; tripC: 93 < rule 99 (and by cost: 1.10 > 1.02), above ecms's 90 (1.10 < 1.20)
    assert [(r["trip"], r["loses_to"], r["loses_by_cost_to"]) for r in rows] == [
        ("tripA", ["ecms"], []), ("tripB", [], ["ecms"]), ("tripC", ["rule"], ["rule"])]
    assert rows[2]["rule_pct_of_dp"] == 99 and rows[2]["ecms_cost_ratio"] == pytest.approx(1.2)
    assert rows[1]["seen"] and not rows[0]["seen"]  # tripB is the policy's training cycle
    assert fl.loss_counts(per_trip, rows) == {"pol": {"trips": 3, "rule": 1, "ecms": 1, "any": 2,
                                                      "rule_cost": 1, "ecms_cost": 1, "any_cost": 2}}


def test_cost_and_its_extrapolation():
    rule_a = fl.decision_seconds({"steps": 100, "methods": {"dp": {"decision_us": None},
                                                            "rule": {"decision_us": 20000.0}}})
    assert rule_a == {"rule": pytest.approx(2.0)}  # 20 ms x 100 steps; DP has no decisions
    c = fl.cost({"a": {"steps": 100, "wall_s": 10.0, "dp_solve_s": 4.0, "curve_s": 2.0, "method_s": rule_a},
                 "b": {"steps": 300, "wall_s": 20.0, "dp_solve_s": 8.0, "curve_s": 6.0, "method_s": {"rule": 1.0}}},
                1000, 10)
    assert c["method_s_per_1000_steps"] == {"rule": pytest.approx(7.5)}  # 3 s over 400 steps
    # 30 s over 400 steps: 75 s per 1000 steps, 75 s for the catalog's 1000; DP 12 s -> 30 s
    assert (c["trips"], c["steps"], c["wall_s_total"]) == (2, 400, 30.0)
    assert c["wall_s_per_1000_steps"] == pytest.approx(75.0) and c["wall_s_catalog_estimate"] == pytest.approx(75.0)
    assert c["dp_solve_s_per_1000_steps"] == pytest.approx(30.0) and c["curve_s_catalog_estimate"] == pytest.approx(20.0)
