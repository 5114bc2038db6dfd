"""Evaluation figures are produced: PNG files that exist, are non-empty and have the intended size;
the markdown report embeds exactly the figures that exist."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from hevems_cli.configs.common import VehicleConfig
from hevems_cli.configs.simulate import RuleControllerConfig
from hevems_cli.controllers.rule import rule_policy
from hevems_cli.cycles import Cycle
from hevems_cli.dp.soc_correction import DPReference, FuelSocCurve
from hevems_cli.evaluation import figures as eval_figures
from hevems_cli.evaluation.report import markdown, text_table
from hevems_cli.evaluation.scoring import add_pct_of_dp, score
from hevems_cli.model.api import prepare_steps, rollout
from hevems_cli.model.build import build_powertrain

DPI = 110  # hevems_cli.plots._save


def png_size(path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


def assert_png(path, width_in: float, height_in: float):
    """Saved with a tight bounding box: within 20 % of the figure size at 110 dpi."""
    assert path.exists() and path.stat().st_size > 5000
    w, h = png_size(path)
    assert w == pytest.approx(width_in * DPI, rel=0.2) and h == pytest.approx(height_in * DPI, rel=0.2)


@pytest.fixture(scope="module")
def tiny():
    pt = build_powertrain(VehicleConfig())
    cyc = Cycle.standard("nycc")
    steps = prepare_steps(pt, Cycle(cyc.name, cyc.time_s[:200], cyc.speed_mps[:200]))
    rule = rollout(pt, steps, rule_policy(RuleControllerConfig(), steps, pt.pe_max_w), 0.6, 0.6, 500.0)
    eager = rollout(pt, steps, lambda k, soc: 8000.0 if steps.p_demand_w[k] > 0 else 0.0, 0.6, 0.6, 500.0)
    return pt, steps, {"dp": rule, "rule": rule, "ddpg_expert": eager}


def test_every_figure_is_a_png_of_the_intended_size(tiny, tmp_path):
    pt, steps, tr = tiny
    assert_png(eval_figures.soc_figure(tr, tmp_path / "soc.png", "tiny"), 9, 3.8)
    assert_png(eval_figures.power_split_figure("ddpg_expert", tr["ddpg_expert"], tr["dp"], tmp_path / "ps.png", "tiny"), 9, 5.5)
    ep = np.arange(1, 41)
    curves = {"ddpg_expert": (ep, -500.0 + 5 * ep), "dql": (ep[:2], np.array([-900.0, -800.0]))}
    assert_png(eval_figures.reward_figure(curves, tmp_path / "rewards.png"), 11, 4.2)
    assert_png(eval_figures.operating_points_figure(pt, tr, tmp_path / "op.png", "tiny"), 3 * 4.6, 3.8)
    s = np.linspace(0.58, 0.62, 5)
    corr = DPReference("tiny", 40.0, 0.6, 0.6, 456.0, FuelSocCurve.from_points(s, 40.0 + 373.0 * (s - 0.6)))
    methods = {n: score(df, steps.distance_m, 0.74, corr, kind="x") for n, df in tr.items()}
    assert_png(eval_figures.correction_figure(corr, methods, tmp_path / "corr.png", "tiny"), 8, 4.4)


def test_operating_line_and_torque_curve_come_from_the_model(tiny):
    pt, _, _ = tiny
    w, t = eval_figures.operating_line(pt)
    # every point of the line delivers its power (P = T * w) at a torque the engine can give
    p = pt.line_p0 + pt.line_dp * np.arange(len(pt.line_speed_radps))
    assert np.allclose(w * t, p[p > 0])
    wm, tm = eval_figures.max_torque_curve(pt)
    assert np.all(t <= np.interp(w, wm, tm) + 1e-6)
    assert w.min() >= pt.we_min_radps - 1e-9 and w.max() <= pt.we_max_radps + 1e-9


def test_moving_average_by_hand():
    assert np.allclose(eval_figures.moving_average(np.array([1.0, 2.0, 3.0, 4.0]), 2), [1.0, 1.5, 2.5, 3.5])


def test_report_embeds_existing_figures_and_the_table(tiny, tmp_path):
    _, steps, tr = tiny
    s = np.linspace(0.58, 0.62, 5)
    corr = DPReference("tiny", 40.0, 0.6, 0.6, 456.0, FuelSocCurve.from_points(s, 40.0 + 373.0 * (s - 0.6)))
    methods = {n: score(df, steps.distance_m, 0.74, corr, kind=n if n in ("dp", "rule") else "policy")
               for n, df in tr.items()}
    methods["ddpg_expert"].update({"train_wall_s": 7200.0, "episodes": 12, "train_cycle": "cycle1"})
    add_pct_of_dp(methods)
    eval_figures.soc_figure(tr, tmp_path / "soc.png", "tiny")
    summary = {"cycle": "tiny", "steps": steps.n, "distance_km": steps.distance_m / 1000, "soc_initial": 0.6,
               "methods": methods, "figures": ["soc.png", "rewards.png"],
               "correction": {"dp_g_per_soc": 373.0, "equiv_g_per_soc": 456.0, "eta": 0.3}}
    md = markdown(summary, tmp_path)
    assert "![" in md and "(soc.png)" in md and "rewards.png" not in md  # only files that exist
    row = next(ln for ln in md.splitlines() if ln.startswith("| ddpg_expert"))
    assert "| 2.000 |" in row and "| 12 |" in row  # 7200 s -> 2.000 h
    pct = methods["ddpg_expert"]["pct_of_dp"]
    assert f"{pct:.1f} % of DP" in md and "trained on cycle1" in md
    table = text_table(summary)
    assert table.splitlines()[2].startswith("dp") and table.splitlines()[3].startswith("rule")


def test_report_flags_a_policy_that_is_not_charge_sustaining():
    def m(kind, fuel, soc, pct, pct_eq):
        return {"kind": kind, "fuel_g": fuel, "soc_final": soc, "pct_of_dp": pct, "pct_of_dp_equiv": pct_eq,
                "fuel_corrected_g": fuel, "cost_total": fuel if soc > 0.55 else 10 * fuel}

    summary = {"cycle": "c", "soc_initial": 0.6, "methods": {
        "dp": m("dp", 100.0, 0.598, 100.0, 100.0), "rule": m("rule", 104.0, 0.605, 96.0, 96.5),
        "ddpg": m("policy", 60.0, 0.50, 99.0, 80.0), "dql": m("policy", 130.0, 0.61, 85.0, 84.0)}}
    md = markdown(summary, Path("."))
    ddpg = next(ln for ln in md.splitlines() if ln.startswith("| ddpg |"))
    assert "99.0†" in ddpg and "80.0†" in ddpg
    assert "†" not in next(ln for ln in md.splitlines() if ln.startswith("| dql |"))
    say = {ln.split("**")[1]: ln for ln in md.splitlines() if ln.startswith("- **")}
    assert "not charge-sustaining (SoC_N − SoC_0 = -0.100)" in say["ddpg"] and "80.0 % with the constant" in say["ddpg"]
    assert "Eq. 10 cost is 6.0× DP" in say["ddpg"]
    assert "beats the rule-based baseline" in say["ddpg"] and "does not beat" in say["dql"]
