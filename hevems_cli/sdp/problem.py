"""The SDP's discrete problem: the DP's grids and model tables, one "step" per driving state.

Each driving state w of the chain is a step of a synthetic cycle at its representative (mean speed,
acceleration), with the chain's time step: `dp.problem.build_tables` then gives exactly what DP
uses per step (fuel, battery power, SoC change, static feasibility, braking = engine off, extra
actions where the grid cannot serve a step). A representative the vehicle cannot serve (faster or
harder than the vehicle can drive, only ever reached through smoothing) has its demand clipped to
the deliverable fraction, as `problem.trace_miss` does for a cycle.

Key-off cost (the shortest-path form of Opila et al.): phi(SoC) = g_per_soc * (target - SoC)
+ weight_g * (SoC - target)^2, charged once when the trip ends, on the SoC after the last step.
With g_per_soc the marginal fuel value of charge (DP's fuel-vs-final-SoC slope, ~365 g per unit on
UDDS with delta = 500) this is the SoC correction every controller is judged on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hevems_cli.dp.problem import Grid, Tables, Terminal, build_tables, make_grid
from hevems_cli.errors import HevError
from hevems_cli.model import api, powertrain
from hevems_cli.model.api import CycleSteps
from hevems_cli.model.powertrain import Powertrain
from hevems_cli.sdp.driver_model import DriverModel


@dataclass(frozen=True)
class KeyOffTerminal(Terminal):
    """phi of the module docstring, as a DP `Terminal` (mode "soft"), so DP can solve a trip with
    exactly the SDP's key-off cost (the DP <= SDP comparison)."""

    g_per_soc: float = 0.0

    def cost(self, soc):
        soc = np.asarray(soc, dtype=float)
        return self.g_per_soc * (self.soc_target - soc) + self.weight_g * (soc - self.soc_target) ** 2

    def describe(self) -> str:
        return (f"key-off {self.g_per_soc:g} g * ({self.soc_target:g} - SoC) + "
                f"{self.weight_g:g} g * (SoC - {self.soc_target:g})^2")


def make_keyoff(sdp_cfg, problem) -> KeyOffTerminal:
    target = problem.soc_initial if sdp_cfg.keyoff_soc is None else float(sdp_cfg.keyoff_soc)
    if not sdp_cfg.keyoff_weight_g >= 0.0:
        raise HevError(f"sdp.keyoff_weight_g: must be >= 0, got {sdp_cfg.keyoff_weight_g}")
    return KeyOffTerminal(mode="soft", soc_target=float(target), tol=0.0, weight_g=float(sdp_cfg.keyoff_weight_g),
                          g_per_soc=float(sdp_cfg.keyoff_g_per_soc))


def state_steps(pt: Powertrain, model: DriverModel) -> CycleSteps:
    """One step per driving state at its representative, demand clipped where undeliverable.

    "va": the model's wheel demand at (v, a) (v0, v1 around the mean). "vp": the mean demand
    itself, force = P_d / v (none at standstill)."""
    v, a, dt = model.speed_rep_mps, model.accel_rep_mps2, model.dt_s
    vbar, acc, force, pd_ = (np.empty(model.n) for _ in range(4))
    for w in range(model.n):
        vbar[w], acc[w], force[w], pd_[w] = powertrain.wheel_demand(pt, v[w] - 0.5 * a[w] * dt, v[w] + 0.5 * a[w] * dt, dt)
    if model.grid.kind == "vp":
        moving = vbar > 1e-6
        pd_ = np.where(moving, model.power_rep_w, 0.0)
        force = np.where(moving, pd_ / np.where(moving, vbar, 1.0), 0.0)
    lam = api._deliverable(pt, vbar, force, pd_, api.FEASIBILITY_GRID_W)
    requested = pd_.copy()
    force, pd_ = force * lam, pd_ * lam
    return CycleSteps(name="driver-model", time_s=dt * np.arange(model.n), dt_s=np.full(model.n, dt),
                      v0_mps=vbar - 0.5 * acc * dt, v1_mps=vbar + 0.5 * acc * dt, vbar_mps=vbar, accel_mps2=acc,
                      force_n=force, p_demand_w=pd_, p_demand_requested_w=requested,
                      trace_misses=int((lam < 1.0).sum()), distance_m=0.0)


def sdp_grid(pt: Powertrain, sdp_cfg) -> Grid:
    """SoC grid soc_min..soc_max by soc_step (inside the vehicle's window), engine power 0..max by pe_step_w."""
    grid = make_grid(pt, sdp_cfg)
    if grid.soc[0] < pt.soc_min - 1e-12 or grid.soc[-1] > pt.soc_max + 1e-12:
        raise HevError(f"sdp.soc_min/soc_max: the SoC grid [{grid.soc[0]}, {grid.soc[-1]}] must lie inside the "
                       f"vehicle's window [{pt.soc_min}, {pt.soc_max}]")
    return grid


def build_state_tables(pt: Powertrain, model: DriverModel, grid: Grid) -> tuple[Grid, Tables, CycleSteps]:
    """(grid, tables, steps): DP's per-step tables with one step per driving state."""
    if pt.battery_table:
        raise HevError("sdp: the table battery (SoC-dependent rate) is not supported; use the constant battery")
    steps = state_steps(pt, model)
    grid, tables = build_tables(pt, steps, grid)
    return grid, tables, steps


def sampled_steps(pt: Powertrain, model: DriverModel, seq: np.ndarray, name: str = "sampled") -> CycleSteps:
    """A trip sampled from the chain (a state sequence) as the steps every controller runs on: each
    step is its state's representative, exactly what the SDP optimises over."""
    st = state_steps(pt, model)
    seq = np.asarray(seq, dtype=np.int64)
    return CycleSteps(name=name, time_s=model.dt_s * np.arange(len(seq)), dt_s=st.dt_s[seq], v0_mps=st.v0_mps[seq],
                      v1_mps=st.v1_mps[seq], vbar_mps=st.vbar_mps[seq], accel_mps2=st.accel_mps2[seq],
                      force_n=st.force_n[seq], p_demand_w=st.p_demand_w[seq],
                      p_demand_requested_w=st.p_demand_requested_w[seq], trace_misses=0,
                      distance_m=float(np.sum(st.vbar_mps[seq] * st.dt_s[seq])))
