"""`hev simulate`: run a closed-loop controller over a cycle."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from hevems_cli.configs.common import (
    CycleConfig,
    ProblemConfig,
    TrackingConfig,
    VehicleConfig,
    check_fraction,
    check_non_negative,
    check_problem_window,
)
from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.configs.sdp import DriverConfig, SDPGridConfig


class ControllerName(StrEnum):
    rule = "rule"  # the charge-sustaining rule (hevems_cli/controllers/rule.py)
    ecms = "ecms"  # adaptive ECMS (hevems_cli/controllers/ecms.py, the top-level `ecms` node)
    sdp = "sdp"  # the shortest-path SDP's causal policy (hevems_cli/sdp, the top-level `driver` and `sdp` nodes)


@dataclass
class RuleControllerConfig:
    """Charge-sustaining rule (SPEC §5): engine on when demand > p_on_w or SoC < soc_low,
    at P_d + k_soc_w * (soc_target - SoC), on the optimal operating line; off otherwise."""

    name: ControllerName = ControllerName.rule
    p_on_w: float = 5000.0
    soc_low: float = 0.55
    soc_target: float = 0.6
    k_soc_w: float = 20000.0

    def __post_init__(self) -> None:
        check_fraction("controller.soc_low", self.soc_low)
        check_fraction("controller.soc_target", self.soc_target)
        check_non_negative("controller", self, ("k_soc_w",))


@dataclass
class EcmsConfig:
    """Adaptive ECMS (docs/controllers.md): per step the grid engine power minimising
    fuel_g - lambda * dSoC, lambda = lambda_0 + k_p * (SoC_ref - SoC) + the window term."""

    # lambda_0 (g per unit SoC): vehicle (engine's best efficiency, model.equivalence_factor), dp (DP's
    # fuel-final-SoC slope on lambda0_cycle, final SoC pinned at SoC_0 + lambda0_dp_offsets) or value
    lambda0_source: str = "vehicle"
    lambda0_g_per_soc: float | None = None
    lambda0_cycle: str = "udds"
    lambda0_dp_offsets: list[float] = field(default_factory=lambda: [-0.02, 0.0, 0.02])
    # feedback on SoC_ref - SoC, g per unit SoC per unit SoC
    k_p: float = 2000.0
    # share of the kinetic energy a stop returns to the battery, counted as stored charge by the
    # feedback (0: textbook A-ECMS; about 0.6 on cycle1 with this model, docs/controllers.md)
    kinetic_fraction: float = 0.0
    # SoC window: beyond [soc_low, soc_high] lambda gets k_window * distance (soft); with
    # hard_window, powers that would leave the window are not candidates (unless none is left)
    soc_low: float = 0.5
    soc_high: float = 0.7
    k_window: float = 20000.0
    hard_window: bool = False
    # engine-power candidates 0, grid_step_w, ..., P_max (the maximum always included)
    grid_step_w: float = 250.0
    # DP grid for lambda0_source=dp
    dp: DPGridConfig = field(default_factory=lambda: DPGridConfig(progress=False, cache=False, plots=False))


@dataclass
class SimulateConfig:
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    cycle: CycleConfig = field(default_factory=CycleConfig)
    problem: ProblemConfig = field(default_factory=ProblemConfig)
    # controller.name (rule | ecms) picks the controller; the rule's parameters are controller.*
    controller: RuleControllerConfig = field(default_factory=RuleControllerConfig)
    ecms: EcmsConfig = field(default_factory=EcmsConfig)
    driver: DriverConfig = field(default_factory=DriverConfig)
    sdp: SDPGridConfig = field(default_factory=SDPGridConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    plots: bool = True


    def __post_init__(self) -> None:
        check_problem_window(self.vehicle, self.problem)

SCHEMA = SimulateConfig
