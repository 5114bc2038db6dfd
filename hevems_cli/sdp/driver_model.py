"""A Markov chain of the driver: the states a controller sees, their transitions and key-off.

Driving state w = (speed bin, power-demand bin) of one step (`CycleSteps.vbar_mps`,
`p_demand_w`; kind "vp", the default) or (speed bin, acceleration bin) (kind "va"). Either pair
fixes the step's demand, so the SDP evaluates the powertrain at the state's representative (the
mean of its visits) as `hev dp` does at a cycle's step. docs/sdp.md has the measurement that
chose (v, P_d): at the same number of states it predicts the step's demand and the next step's
better on held-out trips.

Estimated from a named list of trips by counting, per state: the next state within the trip
(C[w, w']) and the trip ending after it (key-off, e[w]). Smoothing (Lidstone, `alpha` pseudo-visits
per state) mixes in a prior that a never-visited state also has: the next speed is the kinematic
successor of the bin's representative (v + a dt, split linearly between its two speed bins), its
second-axis bin distributed as seen at that speed (all trips pooled; the global distribution where that speed
was never seen), and key-off with the pooled key-off rate of the speed bin. So

    p_end(w)    = (e[w] + alpha * p0_end(w)) / (n[w] + alpha)
    P(w' | w)   = (C[w, w'] + alpha * (1 - p0_end(w)) * P0(w' | w)) / (n[w] - e[w] + alpha * (1 - p0_end(w)))

with n[w] the visits, P(. | w) the next state given the trip goes on (rows sum to 1).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hevems_cli.configs.sdp import DriverConfig
from hevems_cli.errors import HevError
from hevems_cli.io import atomic_write, write_json_atomic

ARTEFACT_JSON = "driver_model.json"
ARTEFACT_NPZ = "driver_model.npz"
FORMAT = 1
ARRAYS = ("P", "p_end", "counts", "ends", "visits", "speed_rep_mps", "accel_rep_mps2", "power_rep_w")


STATE_KINDS = ("vp", "va")
GRID_FIELDS = ("speed_step_mps", "speed_max_mps", "power_step_w", "power_max_w", "accel_step_mps2", "accel_max_mps2")


@dataclass(frozen=True)
class StateGrid:
    """Speed bins 0, dv, ..., v_max (round to nearest) x a second axis, symmetric about 0:
    the step's power demand P_d (kind "vp", bins of power_step_w up to +-power_max_w) or its
    acceleration (kind "va", bins of accel_step_mps2 up to +-accel_max_mps2)."""

    # the defaults are the config's (`driver.*`): one source
    kind: str = DriverConfig.kind
    speed_step_mps: float = DriverConfig.speed_step_mps
    speed_max_mps: float = DriverConfig.speed_max_mps
    power_step_w: float = DriverConfig.power_step_w
    power_max_w: float = DriverConfig.power_max_w
    accel_step_mps2: float = DriverConfig.accel_step_mps2
    accel_max_mps2: float = DriverConfig.accel_max_mps2

    @classmethod
    def from_config(cls, driver_cfg) -> StateGrid:
        """The grid of a `driver` config node (typed or DictConfig)."""
        return cls(kind=str(driver_cfg.kind), **{f: float(getattr(driver_cfg, f)) for f in GRID_FIELDS})

    def __post_init__(self) -> None:
        if self.kind not in STATE_KINDS:
            raise HevError(f"driver.kind: '{self.kind}' is not one of {', '.join(STATE_KINDS)}")
        for name in GRID_FIELDS:
            if not getattr(self, name) > 0.0:
                raise HevError(f"driver.{name}: must be > 0, got {getattr(self, name)}")

    @property
    def _x(self) -> tuple[float, float]:
        if self.kind == "vp":
            return self.power_step_w, self.power_max_w
        return self.accel_step_mps2, self.accel_max_mps2

    @property
    def n_speed(self) -> int:
        return int(round(self.speed_max_mps / self.speed_step_mps)) + 1

    @property
    def n_x(self) -> int:
        step, top = self._x
        return 2 * int(round(top / step)) + 1

    @property
    def n(self) -> int:
        return self.n_speed * self.n_x

    def speed_centres(self) -> np.ndarray:
        return self.speed_step_mps * np.arange(self.n_speed)

    def x_centres(self) -> np.ndarray:
        """Centres of the second axis (W for "vp", m/s^2 for "va")."""
        half = self.n_x // 2
        return self._x[0] * np.arange(-half, half + 1)

    def index(self, speed_mps, accel_mps2, p_demand_w=None) -> np.ndarray:
        """State index of each step: nearest bin, clamped to the grid ("vp" needs p_demand_w)."""
        i = np.clip(np.rint(np.asarray(speed_mps, float) / self.speed_step_mps), 0, self.n_speed - 1)
        if self.kind == "vp" and p_demand_w is None:
            raise HevError("sdp: a (speed, power demand) driver model needs each step's power demand")
        x = np.asarray(p_demand_w if self.kind == "vp" else accel_mps2, float)
        half = self.n_x // 2
        j = np.clip(np.rint(x / self._x[0]), -half, half) + half
        return (i * self.n_x + j).astype(np.int64)

    def split(self, w) -> tuple[np.ndarray, np.ndarray]:
        """(speed bin, second-axis bin) of state indices."""
        w = np.asarray(w, dtype=np.int64)
        return w // self.n_x, w % self.n_x


@dataclass
class DriverModel:
    """The chain: P [W, W] (next state given the trip goes on), p_end [W], and what it came from."""

    grid: StateGrid
    P: np.ndarray  # [W, W], rows sum to 1
    p_end: np.ndarray  # [W] probability that the trip ends after a step in state w
    counts: np.ndarray  # [W, W] observed transitions within trips
    ends: np.ndarray  # [W] observed key-offs
    visits: np.ndarray  # [W] observed steps
    speed_rep_mps: np.ndarray  # [W] representative speed (mean of the visits; bin centre if none)
    accel_rep_mps2: np.ndarray  # [W] representative acceleration (mean of the visits; "va": centre if none)
    power_rep_w: np.ndarray  # [W] representative demand ("vp": mean of the visits, centre if none; "va": NaN)
    alpha: float
    dt_s: float
    trips: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return self.grid.n

    def csr(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ptr [W + 1], col, prob): the non-zero transitions row by row, for the kernels."""
        nz = self.P > 0.0
        ptr = np.zeros(self.n + 1, dtype=np.int64)
        np.cumsum(nz.sum(axis=1), out=ptr[1:])
        rows, cols = np.nonzero(nz)
        return ptr, cols.astype(np.int64), np.ascontiguousarray(self.P[rows, cols])

    def sample(self, rng: np.random.Generator, start: int, max_steps: int = 100000) -> np.ndarray:
        """One trip's state sequence from `start` until key-off (or `max_steps`)."""
        cum = np.cumsum(self.P, axis=1)
        seq = [int(start)]
        while len(seq) < max_steps and rng.random() >= self.p_end[seq[-1]]:
            row = cum[seq[-1]]
            seq.append(int(min(np.searchsorted(row, rng.random() * row[-1], side="right"), self.n - 1)))
        return np.array(seq, dtype=np.int64)

    def summary(self) -> dict:
        visited = self.visits > 0
        return {"states": int(self.n), "states_visited": int(visited.sum()), "trips": len(self.trips),
                "steps": int(self.visits.sum()), "transitions_nonzero": int((self.P > 0).sum()),
                "mean_trip_steps": float(self.visits.sum() / max(1, self.ends.sum())), "alpha": self.alpha}


# ---------------------------------------------------------------- estimation


def count(sequences, n_states: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(C [W, W], e [W], n [W]) from state sequences, one per trip; each trip ends after its last step."""
    C = np.zeros((n_states, n_states))
    e = np.zeros(n_states)
    for seq in sequences:
        seq = np.asarray(seq, dtype=np.int64)
        if len(seq) == 0:
            continue
        np.add.at(C, (seq[:-1], seq[1:]), 1.0)
        e[seq[-1]] += 1.0
    return C, e, C.sum(axis=1) + e


def _prior(grid: StateGrid, C, e, n, v_rep, a_rep, dt_s) -> tuple[np.ndarray, np.ndarray]:
    """(P0 [W, W], p0_end [W]): kinematic next speed, pooled second axis at it, pooled key-off."""
    vi, aj = grid.split(np.arange(grid.n))
    by_speed = np.zeros((grid.n_speed, grid.n_x))
    np.add.at(by_speed, (vi, aj), n)
    glob = by_speed.sum(axis=0) + 1.0 / grid.n_x  # never empty
    acc_dist = np.where(by_speed.sum(axis=1, keepdims=True) > 0, by_speed, glob[None, :])
    acc_dist = acc_dist / acc_dist.sum(axis=1, keepdims=True)
    # the kinematic next speed split linearly between its two bins (rounding it would keep a slow
    # drift in its bin forever: an unvisited state would then never reach key-off)
    u = np.clip((v_rep + a_rep * dt_s) / grid.speed_step_mps, 0, grid.n_speed - 1)
    lo = np.floor(u).astype(int)
    f = u - lo
    hi = np.minimum(lo + 1, grid.n_speed - 1)
    P0 = np.zeros((grid.n, grid.n))
    for w in range(grid.n):
        P0[w, lo[w] * grid.n_x:(lo[w] + 1) * grid.n_x] += (1.0 - f[w]) * acc_dist[lo[w]]
        P0[w, hi[w] * grid.n_x:(hi[w] + 1) * grid.n_x] += f[w] * acc_dist[hi[w]]
    ends_v = np.bincount(vi, weights=e, minlength=grid.n_speed)
    visits_v = np.bincount(vi, weights=n, minlength=grid.n_speed)
    rate_v = np.divide(ends_v, visits_v, out=np.zeros(grid.n_speed), where=visits_v > 0)
    return P0, rate_v[vi]


def representatives(grid: StateGrid, seqs, speeds, accels, powers, accel_of=None):
    """Mean observed (speed, acceleration, demand) per state; bin centres where never visited (an
    unvisited "vp" state: `accel_of(v, P_d)`, the vehicle's acceleration at that demand, else 0)."""
    vi, xj = grid.split(np.arange(grid.n))
    v_rep = grid.speed_centres()[vi].astype(float)
    x_rep = grid.x_centres()[xj].astype(float)
    if grid.kind == "va":
        a_rep = x_rep.copy()
    else:
        a_rep = np.zeros(grid.n) if accel_of is None else np.array([accel_of(v, p) for v, p in zip(v_rep, x_rep, strict=True)])
    p_rep = x_rep.copy() if grid.kind == "vp" else np.full(grid.n, np.nan)
    if len(seqs):
        w = np.concatenate(seqs)
        cnt = np.bincount(w, minlength=grid.n)
        seen = cnt > 0
        for rep, obs in ((v_rep, speeds), (a_rep, accels), (p_rep, powers)):
            if obs is not None and len(obs) and not (grid.kind == "va" and obs is powers):
                tot = np.bincount(w, weights=np.concatenate(obs), minlength=grid.n)
                rep[seen] = tot[seen] / cnt[seen]
    return v_rep, a_rep, p_rep


def smooth(C, e, n, P0, p0_end, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """(P, p_end) of the module docstring."""
    if not alpha > 0.0:
        raise HevError(f"driver.alpha: must be > 0 (a never-visited state needs a prior), got {alpha}")
    p_end = (e + alpha * p0_end) / (n + alpha)
    go_on = C + alpha * (1.0 - p0_end)[:, None] * P0
    tot = go_on.sum(axis=1, keepdims=True)
    P = np.divide(go_on, tot, out=np.zeros_like(go_on), where=tot > 0)
    stuck = tot[:, 0] <= 0  # p_end = 1 and no prior to go on: any row, never used
    P[stuck] = P0[stuck]
    return P, p_end


def estimate_from_states(grid: StateGrid, seqs, speeds=None, accels=None, powers=None, *, alpha: float = 1.0,
                         dt_s: float = 1.0, trips=(), accel_of=None) -> DriverModel:
    """The chain from per-trip state sequences (and the observed speed/acceleration/demand per step)."""
    seqs = [np.asarray(s, dtype=np.int64) for s in seqs]
    if speeds is None:
        speeds = [grid.speed_centres()[grid.split(s)[0]] for s in seqs]
    C, e, n = count(seqs, grid.n)
    v_rep, a_rep, p_rep = representatives(grid, seqs, speeds, accels, powers, accel_of)
    P0, p0_end = _prior(grid, C, e, n, v_rep, a_rep, dt_s)
    P, p_end = smooth(C, e, n, P0, p0_end, alpha)
    return DriverModel(grid=grid, P=P, p_end=p_end, counts=C, ends=e, visits=n, speed_rep_mps=v_rep,
                       accel_rep_mps2=a_rep, power_rep_w=p_rep, alpha=float(alpha), dt_s=float(dt_s),
                       trips=[str(t) for t in trips])


def estimate(cycles, grid: StateGrid | None = None, *, alpha: float = 1.0, pt=None) -> DriverModel:
    """The chain from `Cycle`s (each one trip, one shared time step): each step's state from its
    mean speed and acceleration, and ("vp") its power demand on the vehicle `pt` (the model's own
    `wheel_demand`, as every stage computes it)."""
    from hevems_cli.model import api

    grid = grid or StateGrid()
    if not cycles:
        raise HevError("sdp: the driver model needs at least one trip")
    if grid.kind == "vp" and pt is None:
        raise HevError("sdp: a (speed, power demand) driver model needs the vehicle (pt)")
    seqs, speeds, accels, powers, dts = [], [], [], [], []
    for cyc in cycles:
        v, t = cyc.speed_mps, cyc.time_s
        vbar, acc = 0.5 * (v[:-1] + v[1:]), np.diff(v) / np.diff(t)
        pd_ = api._demand_arrays(pt, v, t)[3] if pt is not None else np.full(len(vbar), np.nan)
        seqs.append(grid.index(vbar, acc, pd_))
        speeds.append(vbar)
        accels.append(acc)
        powers.append(pd_)
        dts.append(np.diff(t))
    dt = np.concatenate(dts)
    if np.ptp(dt) > 1e-6:
        raise HevError(f"sdp: the trips must share one time step (found {dt.min():g} to {dt.max():g} s)")
    return estimate_from_states(grid, seqs, speeds, accels, powers if pt is not None else None, alpha=alpha,
                                dt_s=float(dt[0]), trips=[c.name for c in cycles],
                                accel_of=None if pt is None else _accel_of(pt))


def _accel_of(pt):
    """(v, P_d) -> the acceleration at which the vehicle demands P_d at speed v (0 at standstill)."""
    from hevems_cli.model import powertrain

    def accel(v: float, p_w: float) -> float:
        if v <= 1e-6:
            return 0.0
        f_road = powertrain.wheel_demand(pt, v, v, 1.0)[2]
        return float((p_w / v - f_road) / pt.mass_kg)

    return accel


def distance(a: DriverModel, b: DriverModel, weights: np.ndarray | None = None) -> float:
    """Largest total-variation distance between the two chains' rows, key-off included as an outcome,
    over states with weight > 0 (default: all)."""
    ra = np.concatenate([(1 - a.p_end)[:, None] * a.P, a.p_end[:, None]], axis=1)
    rb = np.concatenate([(1 - b.p_end)[:, None] * b.P, b.p_end[:, None]], axis=1)
    tv = 0.5 * np.abs(ra - rb).sum(axis=1)
    sel = np.ones(len(tv), bool) if weights is None else np.asarray(weights) > 0
    return float(tv[sel].max())


# ---------------------------------------------------------------- artefact


def save(model: DriverModel, folder: str | Path) -> Path:
    """driver_model.npz (arrays) + driver_model.json (grid, alpha, dt, the trip ids, summary)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    arrays = {k: getattr(model, k) for k in ARRAYS}

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)

    atomic_write(folder / ARTEFACT_NPZ, write)
    meta = {"format": FORMAT, "grid": model.grid.__dict__, "alpha": model.alpha, "dt_s": model.dt_s,
            "trips": model.trips, "summary": model.summary()}
    write_json_atomic(folder / ARTEFACT_JSON, meta)
    return folder


def load(folder: str | Path) -> DriverModel:
    folder = Path(folder)
    try:
        meta = json.loads((folder / ARTEFACT_JSON).read_text())
        arrays = np.load(folder / ARTEFACT_NPZ)
        return DriverModel(grid=StateGrid(**meta["grid"]), alpha=float(meta["alpha"]), dt_s=float(meta["dt_s"]),
                           trips=list(meta["trips"]), **{k: arrays[k] for k in arrays.files})
    except (OSError, KeyError, ValueError) as exc:
        raise HevError(f"sdp: cannot read the driver model in {folder}: {exc}") from exc
