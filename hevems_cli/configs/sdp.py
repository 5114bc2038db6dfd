"""`hev sdp` config schema: the driver model (the chain's trips and state grid) and the SDP grids."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from hevems_cli.configs.common import (
    CycleConfig,
    ProblemConfig,
    TrackingConfig,
    TrackingMode,
    VehicleConfig,
    check_problem_window,
)


class SDPKernel(StrEnum):
    numba = "numba"  # the jitted sweep
    numpy = "numpy"  # the plain reference implementation of the same sweep


class SDPPolicyMode(StrEnum):
    reminimise = "reminimise"  # per step: min over actions at the actual demand and SoC, E[J] of the state
    table = "table"  # the policy table looked up at (state, SoC), interpolated in SoC, projected


@dataclass
class DriverConfig:
    """The Markov chain of the driver (docs/sdp.md): its trips and state grid."""

    # trip ids / cycle names the chain is estimated from (default: the training split)
    trips: list[str] = field(default_factory=list)
    split: str | None = "leave_vehicles_out"  # conf/split/NAME.yaml's `train` when `trips` is empty
    catalog_dir: str = "data/catalog"
    kind: str = "vp"  # (speed, power demand) or "va" (speed, acceleration): docs/sdp.md
    speed_step_mps: float = 2.0
    speed_max_mps: float = 36.0
    power_step_w: float = 4000.0
    power_max_w: float = 20000.0
    accel_step_mps2: float = 0.5
    accel_max_mps2: float = 2.5
    alpha: float = 1.0  # pseudo-visits of the smoothing prior per state


@dataclass
class SDPGridConfig:
    """Grids (as `dp`), key-off cost, value iteration and outputs of the SDP (docs/sdp.md)."""

    soc_min: float = 0.2
    soc_max: float = 0.9
    soc_step: float = 0.005
    pe_step_w: float = 1000.0
    pe_max_w: float | None = None
    # key-off cost phi(SoC) = keyoff_g_per_soc * (target - SoC) + keyoff_weight_g * (SoC - target)^2
    keyoff_soc: float | None = None  # None: problem.soc_initial
    keyoff_g_per_soc: float = 365.0
    keyoff_weight_g: float = 1.0e4
    # cost of a (state, SoC) no action can serve (kernel docstring): finite, or every J is +inf
    unservable_g: float = 1.0e4
    tol_g: float = 0.1  # stop when the bounds on J* are this close (g; solver._iterate)
    max_iterations: int = 20000
    kernel: SDPKernel = SDPKernel.numba
    policy: SDPPolicyMode = SDPPolicyMode.reminimise
    cache: bool = True
    cache_dir: str = ".hev_cache/sdp"
    plots: bool = True
    progress: bool = True


@dataclass
class SDPConfig:
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    cycle: CycleConfig = field(default_factory=CycleConfig)
    problem: ProblemConfig = field(default_factory=ProblemConfig)
    driver: DriverConfig = field(default_factory=DriverConfig)
    sdp: SDPGridConfig = field(default_factory=SDPGridConfig)
    tracking: TrackingConfig = field(default_factory=lambda: TrackingConfig(mode=TrackingMode.background))

    def __post_init__(self) -> None:
        check_problem_window(self.vehicle, self.problem)


SCHEMA = SDPConfig
