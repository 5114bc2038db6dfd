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


class ControllerName(StrEnum):
    rule = "rule"  # the charge-sustaining rule (hevems_cli/controllers/rule.py)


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
class SimulateConfig:
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    cycle: CycleConfig = field(default_factory=CycleConfig)
    problem: ProblemConfig = field(default_factory=ProblemConfig)
    controller: RuleControllerConfig = field(default_factory=RuleControllerConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    plots: bool = True


    def __post_init__(self) -> None:
        check_problem_window(self.vehicle, self.problem)

SCHEMA = SimulateConfig
