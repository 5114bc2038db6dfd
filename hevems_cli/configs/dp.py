"""`hev dp` config schema: the vehicle, cycle and problem shared by every stage, plus the DP grid."""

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


class DPTerminal(StrEnum):
    """The condition on SoC_N (docs/dp.md)."""

    hard = "hard"  # |SoC_N - target| <= terminal_tol
    soft = "soft"  # terminal_weight_g * (SoC_N - target)^2 added to the cost
    free = "free"  # no condition


class DPKernel(StrEnum):
    numba = "numba"  # the jitted kernel
    numpy = "numpy"  # the plain reference implementation of the same recursion


@dataclass
class DPGridConfig:
    """Grids, terminal condition and outputs of the dynamic programme (SPEC §3, seed Eq. 15-17)."""

    # state grid: SoC from soc_min to soc_max (inclusive) in steps of soc_step
    soc_min: float = 0.2
    soc_max: float = 0.9
    soc_step: float = 0.001
    # action grid: engine power 0, pe_step_w, ... up to pe_max_w (None: the vehicle's engine maximum)
    pe_step_w: float = 500.0
    pe_max_w: float | None = None
    # terminal condition on SoC_N: hard (|SoC_N - target| <= terminal_tol), soft (terminal_weight_g
    # * (SoC_N - target)^2 added to the cost) or free (no condition); target None = problem.soc_initial
    terminal: DPTerminal = DPTerminal.hard
    terminal_soc: float | None = None
    terminal_tol: float = 0.005
    terminal_weight_g: float = 1.0e5
    # hard band inside the backward pass: an exact penalty per unit SoC outside the band (docs/dp.md)
    terminal_penalty_g_per_soc: float = 1.0e7
    kernel: DPKernel = DPKernel.numba
    # reuse / store solutions keyed by the content hash of (model, cycle, grid, cost, terminal)
    cache: bool = True
    cache_dir: str = ".hev_cache/dp"
    # fuel vs final SoC: DP with SoC_N pinned to soc_initial + each offset (band +- tradeoff_tol)
    tradeoff: bool = False
    tradeoff_offsets: list[float] = field(default_factory=lambda: [-0.04, -0.02, 0.0, 0.02, 0.04])
    tradeoff_tol: float = 0.001
    plots: bool = True
    progress: bool = True


@dataclass
class DPConfig:
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    cycle: CycleConfig = field(default_factory=CycleConfig)
    problem: ProblemConfig = field(default_factory=ProblemConfig)
    dp: DPGridConfig = field(default_factory=DPGridConfig)
    # background: start-up dominates a DP run (a 0.07 s kernel), and a DP run's consumers read its
    # folder (docs/ARCHITECTURE.md, "Tracking")
    tracking: TrackingConfig = field(default_factory=lambda: TrackingConfig(mode=TrackingMode.background))


    def __post_init__(self) -> None:
        check_problem_window(self.vehicle, self.problem)

SCHEMA = DPConfig
