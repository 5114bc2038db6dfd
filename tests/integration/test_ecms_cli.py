"""`hev simulate controller=ecms` through the CLI (in this process, tests/inprocess.py): the contract
summary and one-line errors. (The controller itself: tests/unit/test_ecms.py.)"""

from __future__ import annotations

import json

import pytest

from tests.inprocess import run_hev as _hev


def test_simulate_ecms_writes_the_contract_summary(workdir):
    res = _hev("simulate", "cycle=hwfet", "controller=ecms", "ecms.k_p=1500", "plots=false",
               "tracking.enabled=false", f"hydra.run.dir={workdir}/run", cwd=workdir)
    assert res.returncode == 0, res.stderr
    summary = json.loads((workdir / "run/summary.json").read_text())
    assert summary["controller"] == "ecms" and summary["cycle"] == "hwfet"
    for key in ("fuel_g", "fuel_l_per_100km", "mpg", "soc_final", "soc_min", "cost_total", "distance_km",
                "lambda0_g_per_soc", "wall_s"):
        assert isinstance(summary[key], float), key
    assert summary["soc_min"] <= min(0.6, summary["soc_final"])
    assert summary["cost_total"] >= summary["fuel_g"]


@pytest.mark.parametrize("override, needle", [
    ("ecms.k_p=-5", "ecms.k_p"),
    ("ecms.lambda0_source=dpp", "ecms.lambda0_source"),
    ("ecms.grid_step_w=fine", "ecms.grid_step_w"),
    ("ecms.lambda0_cycle=nosuch", "ecms.lambda0_cycle"),
])
def test_simulate_ecms_bad_value_fails_in_one_line(workdir, override, needle):
    extra = ["ecms.lambda0_source=dp"] if "lambda0_cycle" in override else []
    res = _hev("simulate", "controller=ecms", override, *extra, "tracking.enabled=false",
               f"hydra.run.dir={workdir}/run", cwd=workdir)
    assert res.returncode != 0
    err = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(err) == 1, res.stderr
    assert err[0].startswith("hev simulate: error:") and needle in err[0]
