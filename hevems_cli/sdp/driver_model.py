"""A Markov chain of the driver: the states a controller sees, their transitions and key-off.

Driving state w = (speed bin, acceleration bin) of one step (the step's mean speed and its
acceleration, `CycleSteps.vbar_mps` / `accel_mps2`): with the speed they fix the step's power
demand through the model's `wheel_demand`, so the SDP evaluates the powertrain at the bin's
representative (v, a) exactly as `hev dp` does at a cycle's step. docs/sdp.md has the measurement
that chose (v, a) over (v, P_d).

Estimated from a named list of trips by counting, per state: the next state within the trip
(C[w, w']) and the trip ending after it (key-off, e[w]). Smoothing (Lidstone, `alpha` pseudo-visits
per state) mixes in a prior that a never-visited state also has: the next speed bin is the
kinematic successor of the bin's representative (v + a dt), its acceleration bin distributed as
the accelerations seen at that speed (all trips pooled; the global distribution where that speed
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

from hevems_cli.errors import HevError
from hevems_cli.io import atomic_write, write_json_atomic

ARTEFACT_JSON = "driver_model.json"
ARTEFACT_NPZ = "driver_model.npz"
FORMAT = 1


@dataclass(frozen=True)
class StateGrid:
    """Speed bins 0, dv, ..., v_max (round to nearest) x acceleration bins -a_max ... a_max by da."""

    speed_step_mps: float = 2.0
    speed_max_mps: float = 36.0
    accel_step_mps2: float = 0.5
    accel_max_mps2: float = 2.5

    def __post_init__(self) -> None:
        for name in ("speed_step_mps", "speed_max_mps", "accel_step_mps2", "accel_max_mps2"):
            if not getattr(self, name) > 0.0:
                raise HevError(f"sdp.driver.{name}: must be > 0, got {getattr(self, name)}")

    @property
    def n_speed(self) -> int:
        return int(round(self.speed_max_mps / self.speed_step_mps)) + 1

    @property
    def n_accel(self) -> int:
        return 2 * int(round(self.accel_max_mps2 / self.accel_step_mps2)) + 1

    @property
    def n(self) -> int:
        return self.n_speed * self.n_accel

    def speed_centres(self) -> np.ndarray:
        return self.speed_step_mps * np.arange(self.n_speed)

    def accel_centres(self) -> np.ndarray:
        half = self.n_accel // 2
        return self.accel_step_mps2 * np.arange(-half, half + 1)

    def index(self, speed_mps, accel_mps2) -> np.ndarray:
        """State index of each (speed, acceleration): nearest bin, clamped to the grid."""
        i = np.clip(np.rint(np.asarray(speed_mps, float) / self.speed_step_mps), 0, self.n_speed - 1)
        half = self.n_accel // 2
        j = np.clip(np.rint(np.asarray(accel_mps2, float) / self.accel_step_mps2), -half, half) + half
        return (i * self.n_accel + j).astype(np.int64)

    def split(self, w) -> tuple[np.ndarray, np.ndarray]:
        """(speed bin, acceleration bin) of state indices."""
        w = np.asarray(w, dtype=np.int64)
        return w // self.n_accel, w % self.n_accel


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
    accel_rep_mps2: np.ndarray  # [W] representative acceleration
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
    """(P0 [W, W], p0_end [W]): kinematic next speed, pooled accelerations at it, pooled key-off."""
    vi, aj = grid.split(np.arange(grid.n))
    by_speed = np.zeros((grid.n_speed, grid.n_accel))
    np.add.at(by_speed, (vi, aj), n)
    glob = by_speed.sum(axis=0) + 1.0 / grid.n_accel  # never empty
    acc_dist = np.where(by_speed.sum(axis=1, keepdims=True) > 0, by_speed, glob[None, :])
    acc_dist = acc_dist / acc_dist.sum(axis=1, keepdims=True)
    nxt_speed = np.clip(np.rint((v_rep + a_rep * dt_s) / grid.speed_step_mps), 0, grid.n_speed - 1).astype(int)
    P0 = np.zeros((grid.n, grid.n))
    for w in range(grid.n):
        P0[w, nxt_speed[w] * grid.n_accel:(nxt_speed[w] + 1) * grid.n_accel] = acc_dist[nxt_speed[w]]
    ends_v = np.bincount(vi, weights=e, minlength=grid.n_speed)
    visits_v = np.bincount(vi, weights=n, minlength=grid.n_speed)
    rate_v = np.divide(ends_v, visits_v, out=np.zeros(grid.n_speed), where=visits_v > 0)
    return P0, rate_v[vi]


def representatives(grid: StateGrid, seqs, speeds, accels) -> tuple[np.ndarray, np.ndarray]:
    """Mean observed (speed, acceleration) per state; the bin centre where never visited."""
    vi, aj = grid.split(np.arange(grid.n))
    v_rep, a_rep = grid.speed_centres()[vi].astype(float), grid.accel_centres()[aj].astype(float)
    if len(seqs):
        w = np.concatenate(seqs)
        cnt = np.bincount(w, minlength=grid.n)
        sv = np.bincount(w, weights=np.concatenate(speeds), minlength=grid.n)
        sa = np.bincount(w, weights=np.concatenate(accels), minlength=grid.n)
        seen = cnt > 0
        v_rep[seen], a_rep[seen] = sv[seen] / cnt[seen], sa[seen] / cnt[seen]
    return v_rep, a_rep


def smooth(C, e, n, P0, p0_end, alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """(P, p_end) of the module docstring."""
    if not alpha > 0.0:
        raise HevError(f"sdp.driver.alpha: must be > 0 (a never-visited state needs a prior), got {alpha}")
    p_end = (e + alpha * p0_end) / (n + alpha)
    go_on = C + alpha * (1.0 - p0_end)[:, None] * P0
    tot = go_on.sum(axis=1, keepdims=True)
    P = np.divide(go_on, tot, out=np.zeros_like(go_on), where=tot > 0)
    stuck = tot[:, 0] <= 0  # p_end = 1 and no prior to go on: any row, never used
    P[stuck] = P0[stuck]
    return P, p_end


def estimate_from_states(grid: StateGrid, seqs, speeds=None, accels=None, *, alpha: float = 1.0,
                         dt_s: float = 1.0, trips=()) -> DriverModel:
    """The chain from per-trip state sequences (and the observed speed/acceleration per step)."""
    seqs = [np.asarray(s, dtype=np.int64) for s in seqs]
    if speeds is None:
        speeds, accels = [], []
        for s in seqs:
            vi, aj = grid.split(s)
            speeds.append(grid.speed_centres()[vi])
            accels.append(grid.accel_centres()[aj])
    C, e, n = count(seqs, grid.n)
    v_rep, a_rep = representatives(grid, seqs, speeds, accels)
    P0, p0_end = _prior(grid, C, e, n, v_rep, a_rep, dt_s)
    P, p_end = smooth(C, e, n, P0, p0_end, alpha)
    return DriverModel(grid=grid, P=P, p_end=p_end, counts=C, ends=e, visits=n, speed_rep_mps=v_rep,
                       accel_rep_mps2=a_rep, alpha=float(alpha), dt_s=float(dt_s), trips=[str(t) for t in trips])


def estimate(cycles, grid: StateGrid | None = None, *, alpha: float = 1.0) -> DriverModel:
    """The chain from `Cycle`s (each one trip, 1 s steps expected): states from (mean speed, acceleration)."""
    grid = grid or StateGrid()
    if not cycles:
        raise HevError("sdp: the driver model needs at least one trip")
    seqs, speeds, accels, dts = [], [], [], []
    for cyc in cycles:
        v, t = cyc.speed_mps, cyc.time_s
        vbar, acc = 0.5 * (v[:-1] + v[1:]), np.diff(v) / np.diff(t)
        seqs.append(grid.index(vbar, acc))
        speeds.append(vbar)
        accels.append(acc)
        dts.append(np.diff(t))
    dt = np.concatenate(dts)
    if np.ptp(dt) > 1e-6:
        raise HevError(f"sdp: the trips must share one time step (found {dt.min():g} to {dt.max():g} s)")
    return estimate_from_states(grid, seqs, speeds, accels, alpha=alpha, dt_s=float(dt[0]),
                                trips=[c.name for c in cycles])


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
    arrays = {k: getattr(model, k) for k in ("P", "p_end", "counts", "ends", "visits", "speed_rep_mps",
                                              "accel_rep_mps2")}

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
