"""`hev eval CYCLE`: trained policies, DP and the causal baselines (rule, ecms, sdp) on one cycle (SPEC §5)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hevems_cli.configs.common import (
    CycleConfig,
    ProblemConfig,
    TrackingConfig,
    VehicleConfig,
    check_problem_window,
)
from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.configs.sdp import DriverConfig, SDPGridConfig
from hevems_cli.configs.simulate import EcmsConfig, RuleControllerConfig
from hevems_cli.configs.split import SplitConfig


@dataclass
class EvalOptions:
    """What to evaluate and how to score it (docs/eval.md)."""

    # MLflow run ids of train runs, or paths of policy folders / checkpoints (a train run's output
    # dir, its policy/ folder, or a file in it). Empty: the latest FINISHED train run of each agent
    # in the store's train experiment.
    runs: list[str] = field(default_factory=list)
    # with runs empty: only these agents (empty = every agent found in the store)
    agents: list[str] = field(default_factory=list)
    # DP on the evaluation cycle (the yardstick; `hev dp`'s grid, terminal condition and cache) and
    # its fuel-final-SoC curve (the exact SoC correction)
    dp: DPGridConfig = field(default_factory=DPGridConfig)
    # final-SoC points of DP's fuel-final-SoC curve: at most this far apart, at least curve_min_points
    curve_soc_spacing: float = 0.01
    curve_min_points: int = 5
    curve_max_points: int = 25  # wider spans get a coarser spacing
    curve_margin: float = 0.01  # the curve spans every method's final SoC and SoC_0, plus this
    # constant-equivalence correction: engine-to-battery conversion efficiency
    correction_eta: float = 0.30
    # the rule-based baseline, as in `hev simulate controller=rule`
    rule: RuleControllerConfig = field(default_factory=RuleControllerConfig)
    # adaptive ECMS, as in `hev simulate controller=ecms` (docs/controllers.md)
    ecms: EcmsConfig = field(default_factory=EcmsConfig)
    plots: bool = True


@dataclass
class EvalConfig:
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    cycle: CycleConfig = field(default_factory=CycleConfig)
    problem: ProblemConfig = field(default_factory=ProblemConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    eval: EvalOptions = field(default_factory=EvalOptions)
    # the `sdp` method: its driver model's trips and the SDP's grids, as `hev sdp` and `hev simulate
    # controller=sdp` take them (the same schema, the same cached solution)
    driver: DriverConfig = field(default_factory=DriverConfig)
    sdp: SDPGridConfig = field(default_factory=SDPGridConfig)
    # split=NAME (conf/split/): every held-out trip of the split (not `cycle`), the policies of the
    # train runs of the same split and fold (docs/study.md)
    split: SplitConfig | None = None


    def __post_init__(self) -> None:
        check_problem_window(self.vehicle, self.problem)

SCHEMA = EvalConfig
