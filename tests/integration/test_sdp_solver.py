"""Shortest-path SDP: brute force on a tiny chain, numba = numpy, DP <= SDP on shipped trips."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
from omegaconf import OmegaConf

from hevems_cli.configs.common import ProblemConfig, VehicleConfig
from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.configs.sdp import SDPGridConfig
from hevems_cli.cycles import load_trip
from hevems_cli.dp.problem import Grid
from hevems_cli.dp.solver import Solver
from hevems_cli.model.api import prepare_steps
from hevems_cli.model.build import build_powertrain
from hevems_cli.paths import CONF_DIR
from hevems_cli.sdp import driver_model as dm
from hevems_cli.sdp.controller import run
from hevems_cli.sdp.kernel import sweep_numba, sweep_numpy
from hevems_cli.sdp.solver import _iterate, solve

# ---------------------------------------------------------------- a tiny chain, by hand

SOC = np.array([0.4, 0.5, 0.6, 0.7])
FUEL = np.array([[0.0, 1.0, 2.5], [0.0, 0.0, 0.0], [0.3, 1.2, 2.0]])  # [W, A]
DSOC = np.array([[-0.1, 0.0, 0.15], [0.04, 0.0, 0.0], [-0.15, -0.05, 0.1]])
BRAKING = np.array([False, True, False])
ACTS = [[0, 1, 2], [0], [0, 1, 2]]
P = np.array([[0.2, 0.5, 0.3], [0.6, 0.1, 0.3], [0.3, 0.3, 0.4]])
PEND = np.array([0.0, 0.3, 0.1])
SOC_MIN, SOC_MAX, SOC_REF, DELTA, K_LIN, K_QUAD, TARGET = 0.4, 0.7, 0.6, 50.0, 8.0, 20.0, 0.6


def _tiny_args():
    ptr = np.array([0, 3, 6, 9], dtype=np.int64)
    col = np.tile(np.arange(3), 3).astype(np.int64)
    act_ptr = np.array([0, 3, 4, 7], dtype=np.int64)
    act_idx = np.array(sum(ACTS, []), dtype=np.int64)
    return ptr, col, P.ravel().copy(), act_ptr, act_idx


def _transition(w, i, j):
    """(feasible, cost, {(w', i'): prob}) of action j in (w, SoC[i]) with interpolation weights."""
    nxt = SOC[i] + DSOC[w, j]
    if BRAKING[w] and nxt > SOC_MAX:
        nxt = max(SOC[i], SOC_MAX)
    if nxt < SOC_MIN - 1e-12 or nxt > SOC_MAX + 1e-12:
        return False, None, None
    cost = FUEL[w, j] + DELTA * min(nxt - SOC_REF, 0.0) ** 2 + PEND[w] * (K_LIN * (TARGET - nxt)
                                                                         + K_QUAD * (nxt - TARGET) ** 2)
    u = (nxt - SOC[0]) / 0.1
    lo = min(int(np.floor(u + 1e-9)), len(SOC) - 1)
    f = u - lo if u - lo > 1e-9 else 0.0
    nxt_w = {}
    for w2 in range(3):
        nxt_w[(w2, lo)] = nxt_w.get((w2, lo), 0.0) + (1 - PEND[w]) * P[w, w2] * (1 - f)
        if f > 0:
            nxt_w[(w2, lo + 1)] = (1 - PEND[w]) * P[w, w2] * f
    return True, cost, nxt_w


def _evaluate(policy):
    """Exact cost of a stationary policy: J = c + M J (a linear solve), or None if infeasible."""
    n = 3 * len(SOC)
    M, c = np.zeros((n, n)), np.zeros(n)
    for (w, i), j in zip(itertools.product(range(3), range(len(SOC))), policy, strict=True):
        ok, cost, nxt = _transition(w, i, j)
        if not ok:
            return None
        c[w * len(SOC) + i] = cost
        for (w2, i2), p in nxt.items():
            M[w * len(SOC) + i, w2 * len(SOC) + i2] += p
    return np.linalg.solve(np.eye(n) - M, c)


def test_tiny_chain_policy_equals_brute_force():
    """Every stationary policy (3 * 1 * 3 actions per SoC point, 3^8 policies) evaluated exactly:
    the SDP's value is the componentwise minimum, and its policy attains it."""
    choices = [ACTS[w] for w in range(3) for _ in SOC]
    best, best_pol = None, None
    for pol in itertools.product(*choices):
        J = _evaluate(pol)
        if J is None:
            continue
        if best is None or J.sum() < best.sum() - 1e-12:
            best, best_pol = J, pol
        best = np.minimum(best, J) if best is not None else J
    J_opt = _evaluate(best_pol)
    np.testing.assert_allclose(J_opt, best, atol=1e-10)  # one policy is optimal in every state

    ptr, col, prob, act_ptr, act_idx = _tiny_args()
    W, S = 3, len(SOC)
    Jout, EJ, pol = np.empty((W, S)), np.empty((W, S)), np.zeros((W, S), dtype=np.int64)
    args = (ptr, col, prob, FUEL, DSOC, BRAKING, act_ptr, act_idx, PEND, SOC, 0.4, 0.1, SOC_MIN, SOC_MAX,
            SOC_REF, DELTA, K_LIN, K_QUAD, TARGET, 1e4)

    def sweep(J):
        res = sweep_numba(J, Jout, EJ, pol, *args)
        return Jout.copy(), res

    Msub = (1 - PEND)[:, None] * P
    G = np.linalg.solve(np.eye(3) - Msub, Msub)
    J, it, res, width, _ = _iterate(sweep, np.zeros((W, S)), G, 1e-11, 100000, False)
    np.testing.assert_allclose(J.ravel(), best, atol=1e-8)
    sweep(J)
    np.testing.assert_allclose(_evaluate(tuple(pol.ravel())), best, atol=1e-8)
    assert width <= 1e-11 and it < 100000

    # the numpy reference: the same sweep
    tables = SimpleNamespace(act_ptr=act_ptr, act_idx=act_idx, dsoc=DSOC, braking=BRAKING, fuel_g=FUEL)
    grid = Grid(soc=SOC, soc0=0.4, dsoc=0.1, pe_w=np.array([0.0, 1.0, 2.0]))
    J0 = np.random.default_rng(0).uniform(0, 5, (W, S))
    Jn, _, pol_np = sweep_numpy(J0, ptr, col, prob, tables, PEND, grid, SOC_MIN, SOC_MAX, SOC_REF, DELTA, K_LIN,
                                K_QUAD, TARGET, 1e4)
    sweep(J0)
    np.testing.assert_allclose(Jn, Jout, rtol=0, atol=1e-12)


# ---------------------------------------------------------------- the training chain, coarse grids

FAST = dict(soc_step=0.01, pe_step_w=2000.0, tol_g=0.5, progress=False)
SHORT_TRIPS = ["cmap_4116361_1_20070313T135528", "cmap_4115957_1_20070409T200610"]  # held out, 415 s, 538 s


@pytest.fixture(scope="module")
def trained():
    split = OmegaConf.load(CONF_DIR / "split" / "leave_vehicles_out.yaml")
    pt = build_powertrain(VehicleConfig())
    model = dm.estimate([load_trip("data/catalog", t) for t in split.train], pt=pt)
    return pt, model, solve(pt, model, ProblemConfig(), SDPGridConfig(**FAST))


def test_numba_equals_numpy_on_the_training_chain(trained):
    pt, model, _ = trained
    a = solve(pt, model, ProblemConfig(), SDPGridConfig(**{**FAST, "max_iterations": 20}))
    b = solve(pt, model, ProblemConfig(), SDPGridConfig(**{**FAST, "max_iterations": 20, "kernel": "numpy"}))
    assert np.isfinite(a.J).all() and not np.isnan(a.EJ).any()
    np.testing.assert_allclose(a.J, b.J, rtol=1e-12, atol=1e-8)  # 20 sweeps of ~1e4 g sums


def test_converged_and_bounded(trained):
    _, _, r = trained
    assert r.converged and r.error_bound_g <= 0.5 and r.iterations < SDPGridConfig().max_iterations


@pytest.mark.parametrize("trip", SHORT_TRIPS)
@pytest.mark.parametrize("mode", ["reminimise", "table"])
def test_dp_not_above_sdp(trained, trip, mode):
    """DP with the SDP's key-off cost as its terminal cost knows the whole trip: its cost is <= the
    causal SDP controller's on every trip (model-exact trajectories on both sides)."""
    pt, model, r = trained
    steps = prepare_steps(pt, load_trip("data/catalog", trip), True)
    sdp = run(pt, steps, r, model.grid, 0.6, mode)
    assert sdp.figures["infeasible_steps"] == 0
    dp = Solver(pt, steps, ProblemConfig(), DPGridConfig(progress=False)).solve(r.keyoff)
    assert dp.cost_total <= sdp.cost_total
    assert sdp.cost_total <= 1.2 * dp.cost_total  # and not absurdly far (a broken policy is)


def test_sdp_beats_ecms_and_rule_on_trips_sampled_from_its_chain(trained):
    """On trips drawn from the chain the SDP optimised for, its mean cost (Eq. 10 + the key-off
    cost, the criterion it minimises) is <= A-ECMS's and the rule's, within 2 standard errors of
    the paired difference (24 trips). The controllers see the same steps; the SDP is causal."""
    from hevems_cli.configs.simulate import EcmsConfig, RuleControllerConfig
    from hevems_cli.controllers.ecms import ecms_policy
    from hevems_cli.controllers.rule import rule_policy
    from hevems_cli.model.api import rollout
    from hevems_cli.sdp.problem import sampled_steps

    pt, model, r = trained
    prob = ProblemConfig()
    rng = np.random.default_rng(7)
    start = int(model.grid.index(0.0, 0.0, 0.0))
    costs = {"sdp": [], "ecms": [], "rule": []}
    for n in range(24):
        steps = sampled_steps(pt, model, model.sample(rng, start, max_steps=1500), f"sampled{n}")
        costs["sdp"].append(run(pt, steps, r, model.grid, 0.6, "reminimise").cost_total)
        for name, pol in (("ecms", ecms_policy(EcmsConfig(), pt, steps, prob)),
                          ("rule", rule_policy(RuleControllerConfig(), steps, pt.pe_max_w))):
            df = rollout(pt, steps, pol, 0.6, prob.soc_ref, prob.delta)
            assert df["feasible"].all()
            costs[name].append(float(df["cost"].sum()) + float(r.keyoff.cost(df["soc_next"].iloc[-1])))
    sdp = np.array(costs["sdp"])
    for name in ("ecms", "rule"):
        diff = sdp - np.array(costs[name])
        se = diff.std(ddof=1) / np.sqrt(len(diff))
        print(f"sdp - {name}: mean {diff.mean():.2f} g, se {se:.2f} g (sdp mean {sdp.mean():.1f} g)")
        assert diff.mean() <= 2.0 * se
