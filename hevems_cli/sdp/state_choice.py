"""The measurement behind the driving state (docs/sdp.md): (speed, acceleration) or (speed, P_d).

For a binning of the training trips' steps, on held-out trips:
- `demand_rms_kw`: RMS of (actual P_d - P_d of the step's state), the error the SDP makes by
  evaluating the powertrain at a state's representative instead of the actual step;
- `next_demand_rms_kw`: RMS of (actual next P_d - E[P_d of the next state | state]) under the
  chain, how well the state predicts what comes next (what the cost-to-go averages over);
- `states_visited` in training.
(v, a)'s representative is the model's demand at the mean (v, a) of the state's visits, what the
SDP uses; (v, P_d)'s is the mean P_d of the visits.
"""

from __future__ import annotations

import numpy as np

from hevems_cli.model import api
from hevems_cli.sdp.driver_model import count, smooth


def _steps(pt, cyc):
    vbar, acc, _, pd_ = api._demand_arrays(pt, cyc.speed_mps, cyc.time_s)
    return vbar, acc, pd_


def _bin(v, x, dv, dx, xmax, nv):
    i = np.clip(np.rint(v / dv), 0, nv - 1)
    half = int(round(xmax / dx))
    j = np.clip(np.rint(x / dx), -half, half) + half
    return (i * (2 * half + 1) + j).astype(np.int64), nv * (2 * half + 1)


def _chain(seqs, n):
    C, e, visits = count(seqs, n)
    P0 = np.full((n, n), 1.0 / n)  # uniform prior: the comparison is about the state, not the prior
    P, _ = smooth(C, e, visits, P0, np.zeros(n), 1e-3)
    return P, visits


def measure(pt, train, test, kind: str, dv: float, dx: float, xmax: float, vmax: float = 36.0) -> dict:
    """The three figures of the module docstring for kind "va" (x = a, m/s^2) or "vp" (x = P_d, W)."""
    nv = int(round(vmax / dv)) + 1

    def states(cyc):
        vbar, acc, pd_ = _steps(pt, cyc)
        return _bin(vbar, acc if kind == "va" else pd_, dv, dx, xmax, nv)[0], vbar, acc, pd_

    tr = [states(c) for c in train]
    n = _bin(np.zeros(1), np.zeros(1), dv, dx, xmax, nv)[1]
    w = np.concatenate([t[0] for t in tr])
    cnt = np.maximum(np.bincount(w, minlength=n), 1)
    if kind == "va":
        mv = np.bincount(w, weights=np.concatenate([t[1] for t in tr]), minlength=n) / cnt
        ma = np.bincount(w, weights=np.concatenate([t[2] for t in tr]), minlength=n) / cnt
        rep = np.array([pt_demand(pt, mv[k], ma[k]) for k in range(n)])
    else:
        rep = np.bincount(w, weights=np.concatenate([t[3] for t in tr]), minlength=n) / cnt
    P, visits = _chain([t[0] for t in tr], n)
    exp_next = P @ rep
    err, err_next = [], []
    for c in test:
        ws, _, _, pd_ = states(c)
        err.append(pd_ - rep[ws])
        err_next.append(pd_[1:] - exp_next[ws[:-1]])
    rms = lambda e: float(np.sqrt(np.mean(np.concatenate(e) ** 2)) / 1000.0)  # noqa: E731
    return {"kind": kind, "dv": dv, "dx": dx, "states": n, "states_visited": int((visits > 0).sum()),
            "demand_rms_kw": rms(err), "next_demand_rms_kw": rms(err_next)}


def pt_demand(pt, v, a, dt=1.0) -> float:
    return float(api.K.wheel_demand(pt, v - 0.5 * a * dt, v + 0.5 * a * dt, dt)[3])
