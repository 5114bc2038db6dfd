"""`hev train` config schema (placeholder: filled in by the train issue)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hevems_cli.configs.common import CycleConfig, ProblemConfig, TrackingConfig, VehicleConfig


@dataclass
class TrainConfig:
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    cycle: CycleConfig = field(default_factory=CycleConfig)
    problem: ProblemConfig = field(default_factory=ProblemConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)


SCHEMA = TrainConfig
