"""`hev train`: DDPG, expert-guided ("modified") DDPG and DQL (docs/train.md).

Each algorithm has its own schema (`DDPGConfig`, `DDPGExpertConfig`, `DQLConfig`, stored in the
ConfigStore as `schema/agent/NAME`); `conf/agent/NAME.yaml` extends its schema, so `agent=dql`
types the `agent` node as `DQLConfig` and a DDPG-only key such as `agent.bc_weight` is refused
at composition. Choices are enums; ranges are checked once, in each dataclass's `__post_init__`
(OmegaConf builds the objects, so a bad value fails there with a one-line `HevError`).

What a resumed run may change is declared on the fields: `metadata={"resume": "free"}` (that key,
or the whole node below it), or `{"resume": ("a", "b")}` on a node field (only those sub-keys).
`resume_free_keys(cfg)` derives the set; every other key is "what is learned" and must match the
checkpoint's. The seed's values are `conf/experiment/paper.yaml`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from enum import StrEnum
from typing import ClassVar

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

from hevems_cli.configs.common import (
    CycleConfig,
    ProblemConfig,
    TrackingConfig,
    VehicleConfig,
    check_problem_window,
)
from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.configs.sdp import DriverConfig, SDPGridConfig
from hevems_cli.configs.split import SplitConfig
from hevems_cli.errors import HevError

FREE = {"resume": "free"}  # field metadata: may differ between a checkpoint and the run resuming it


class AgentName(StrEnum):
    ddpg = "ddpg"
    ddpg_expert = "ddpg_expert"
    dql = "dql"
    bc = "bc"  # behaviour cloning of the expert: the reference point for expert guidance


class NoiseKind(StrEnum):
    gaussian = "gaussian"
    ou = "ou"  # Ornstein-Uhlenbeck, per env


class CriticLoss(StrEnum):
    """The critic's loss of its TD errors (agents.td3.td_loss)."""

    mse = "mse"  # squared error
    huber = "huber"  # Huber, delta 1 (Stable-Baselines3's DQN)


class Shaping(StrEnum):
    ecms = "ecms"
    feedback = "feedback"
    potential = "potential"
    sdp = "sdp"  # the SDP's cost-to-go as the potential (hevems_cli.env.shaping, SdpShapedEnv)
    none = "none"


class ActionKind(StrEnum):
    """What the agent's action is (hevems_cli.env.factor_action): the engine power itself (the seed's),
    or the equivalence factor, the price of charge from which the model picks the engine power."""

    power = "power"
    equivalence = "equivalence"


class ShapingValue(StrEnum):
    engine = "engine"
    dp = "dp"
    equivalence = "equivalence"


class SocCorrection(StrEnum):
    dp = "dp"
    equivalence = "equivalence"


class Deploy(StrEnum):
    last = "last"
    best = "best"  # the smallest gap to DP (SoC-corrected fuel)
    best_cost = "best_cost"  # the smallest Eq. 10 cost, the seed's objective


class ExpertSource(StrEnum):
    dp = "dp"
    logged = "logged"
    sdp = "sdp"  # the SDP's causal controller (hevems_cli.sdp) on each training cycle


def _require(ok: bool, message: str) -> None:
    if not ok:
        raise HevError(message)


def _check_fraction(node: str, **values: float) -> None:
    for key, v in values.items():
        _require(0.0 <= v <= 1.0, f"{node}.{key} must lie in [0, 1], got {v}")


@dataclass
class AgentConfig:
    """What every agent has: networks, discount, replay, update ratio. `name` must match the schema
    (`agent=NAME` chooses both)."""

    NAME: ClassVar[AgentName | None] = None
    name: AgentName = MISSING
    hidden: list[int] = field(default_factory=lambda: [64, 64])
    lr_critic: float = 1e-3  # DDPG critic; DQL's Q-network
    gamma: float = 0.0  # the seed's 0.95 is experiment=paper; docs/train.md ("Discount") says why 0
    batch_size: int = 64
    memory_size: int = 100000  # replay capacity (expert transitions are kept on top of it)
    learning_starts: int = 256  # transitions stored before the first update
    updates_per_step: float = 0.25  # gradient updates per environment transition
    # n-step returns (agents.nstep; DDPG agents and DQL): a replay row spans up to n env steps
    # (1: the one-step TD target; docs/train.md, "The seed's settings": measured under experiment=paper)
    n_step: int = 1
    tau: float = 0.005  # soft target update (DDPG; DQL when target_update_every = 0)
    grad_clip: float = 10.0  # max gradient norm (0: off)
    # engine-on requests start at p_on_min_w (DDPG: a gap in the actor's map; DQL: the first level above 0)
    p_on_min_w: float = 5000.0
    # replay: uniform or prioritised (sum tree, importance weights annealed from per_beta0 to 1)
    prioritized: bool = False
    per_alpha: float = 0.6
    per_beta0: float = 0.4
    per_eps: float = 1e-3

    def __post_init__(self) -> None:
        if self.NAME is not None and self.name != self.NAME:
            raise HevError(f"agent.name: '{getattr(self.name, 'value', self.name)}' does not match the "
                           f"{type(self).__name__} schema (choose the agent with agent={self.NAME.value})")
        for key in ("batch_size", "memory_size"):
            _require(getattr(self, key) >= 1, f"agent.{key} must be >= 1, got {getattr(self, key)}")
        _require(0.0 <= self.gamma <= 1.0, f"agent.gamma must lie in [0, 1], got {self.gamma}")
        _require(0.0 < self.tau <= 1.0, f"agent.tau must lie in (0, 1], got {self.tau}")
        _require(self.n_step >= 1, f"agent.n_step must be >= 1, got {self.n_step}")
        _require(self.updates_per_step >= 0, f"agent.updates_per_step must be >= 0, got {self.updates_per_step}")
        _require(self.learning_starts >= 0, f"agent.learning_starts must be >= 0, got {self.learning_starts}")
        _require(self.lr_critic > 0, f"agent.lr_critic must be > 0, got {self.lr_critic}")
        _require(bool(self.hidden) and min(self.hidden) >= 1, f"agent.hidden: layer sizes >= 1 needed, got {self.hidden}")
        _check_fraction("agent", per_alpha=self.per_alpha, per_beta0=self.per_beta0)


@dataclass
class DDPGConfig(AgentConfig):
    """Conventional DDPG: actor/critic, target networks with soft updates, Gaussian or OU noise."""

    NAME: ClassVar[AgentName] = AgentName.ddpg
    name: AgentName = AgentName.ddpg
    lr_actor: float = 1e-3
    # action space (W): requests <= 0 are engine off; a negative low bound gives "off" a band of
    # the actor's range instead of one point at the edge of its tanh
    action_low_w: float = -6000.0
    action_high_w: float | None = None  # None: the engine's P_max
    # the share of the actor's engine-on range given to requests in (0, p_on_min_w] (agents.action_map,
    # `ActionMap`); 0: they cannot be requested (a gap)
    low_power_share: float = 0.0
    # exploration noise: std as a fraction of the half action range, linearly from noise_std to
    # noise_std_final over training
    noise: NoiseKind = NoiseKind.gaussian
    noise_std: float = 0.2
    noise_std_final: float = 0.05
    ou_theta: float = 0.15
    # epsilon-uniform exploration (DQL's schedule): with probability eps the executed unit action is
    # drawn uniformly on [-1, 1] instead of around the actor's; eps falls linearly from
    # uniform_eps_start to uniform_eps_end over uniform_eps_decay_fraction of training (0: off)
    uniform_eps_start: float = 0.0
    uniform_eps_end: float = 0.0
    uniform_eps_decay_fraction: float = 0.3
    # actor improvement by search (agents.td3, `TD3._policy_loss`): the actor is also pulled to
    # the best of this many unit actions on [-1, 1] where the critic rates it higher (0: off, the
    # default: with the default signal it measured no gain; experiment=paper turns it on, 16)
    action_search: int = 0
    action_search_weight: float = 1.0
    # TD3's three options (Fujimoto et al. 2018; DDPG is TD3 with them off): two critics and the
    # smaller of their targets, noise on the target action, an actor update every policy_delay
    # critic updates (docs/train.md, "The seed's settings": measured under experiment=paper)
    twin_critics: bool = False
    target_noise_std: float = 0.0  # std of the target action's noise, unit action (TD3: 0.2)
    target_noise_clip: float = 0.5
    policy_delay: int = 1
    # the critic's loss of its TD errors: mse (squared error) or huber (delta 1, in reward units)
    critic_loss: CriticLoss = CriticLoss.mse

    def __post_init__(self) -> None:
        super().__post_init__()
        _require(self.policy_delay >= 1, f"agent.policy_delay must be >= 1, got {self.policy_delay}")
        _require(self.target_noise_std >= 0 and self.target_noise_clip >= 0,
                 "agent.target_noise_std and agent.target_noise_clip must be >= 0")
        _require(self.action_search >= 0, f"agent.action_search must be >= 0, got {self.action_search}")
        _require(self.action_search_weight >= 0, f"agent.action_search_weight must be >= 0, got {self.action_search_weight}")
        _require(self.lr_actor > 0, f"agent.lr_actor must be > 0, got {self.lr_actor}")
        _require(0.0 <= self.low_power_share < 1.0 and (self.low_power_share == 0.0 or self.p_on_min_w > 0.0),
                 f"agent.low_power_share must lie in [0, 1) and needs agent.p_on_min_w > 0, got "
                 f"{self.low_power_share} with p_on_min_w {self.p_on_min_w}")
        _require(self.noise_std >= 0 and self.noise_std_final >= 0, "agent.noise_std and noise_std_final must be >= 0")
        _check_fraction("agent", ou_theta=self.ou_theta, uniform_eps_start=self.uniform_eps_start,
                        uniform_eps_end=self.uniform_eps_end)
        _require(self.uniform_eps_decay_fraction > 0,
                 f"agent.uniform_eps_decay_fraction must be > 0, got {self.uniform_eps_decay_fraction}")


@dataclass
class DDPGExpertConfig(DDPGConfig):
    """The seed's modified DDPG: DDPG plus four switchable guidance pieces (ddpg_expert only)."""

    NAME: ClassVar[AgentName] = AgentName.ddpg_expert
    name: AgentName = AgentName.ddpg_expert
    expert_eps0: float = 1.0  # epsilon-mixing: P(execute the expert's action) = eps0 * base^p (0: off)
    expert_eps_base: float = 0.001  # the seed's 1 * 0.001^t, t = p = fraction of training done
    expert_eps_decay: bool = True  # false: epsilon stays eps0 (eps0 = 1: the expert drives throughout)
    expert_noise_std: float = 0.25  # exploration noise around the expert's action when it is executed (0: off)
    expert_preload: bool = True  # expert episodes preloaded into replay (kept, never overwritten)
    bc_weight: float = 1.0  # behaviour-cloning term in the actor loss (0: off)
    bc_decay: bool = True  # scale the BC weight with the same epsilon schedule
    bc_q_filter: bool = True  # clone only where the critic rates the expert's action higher

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_fraction("agent", expert_eps0=self.expert_eps0, expert_eps_base=self.expert_eps_base)
        _require(self.expert_noise_std >= 0, f"agent.expert_noise_std must be >= 0, got {self.expert_noise_std}")
        _require(self.bc_weight >= 0, f"agent.bc_weight must be >= 0, got {self.bc_weight}")


@dataclass
class DQLConfig(AgentConfig):
    """Q-network over n_actions engine powers: 0 and n_actions - 1 levels evenly spaced on
    [p_on_min_w, P_max] (p_on_min_w = 0: evenly on [0, P_max]); epsilon-greedy."""

    NAME: ClassVar[AgentName] = AgentName.dql
    name: AgentName = AgentName.dql
    n_actions: int = 24
    eps_start: float = 1.0
    eps_end: float = 0.02
    eps_decay_fraction: float = 0.5  # fraction of training over which epsilon falls linearly
    target_update_every: int = 0  # hard target copy every N updates (0: soft updates with tau)
    double_q: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        _require(self.n_actions >= 2, f"agent.n_actions must be >= 2, got {self.n_actions}")
        _check_fraction("agent", eps_start=self.eps_start, eps_end=self.eps_end)
        _require(self.target_update_every >= 0, f"agent.target_update_every must be >= 0, got {self.target_update_every}")


@dataclass
class BCConfig(AgentConfig):
    """Behaviour cloning of the expert (agents.bc): DDPG's actor and action space, regressing the
    expert's action; lr_critic, gamma and tau are unused (no critic)."""

    NAME: ClassVar[AgentName] = AgentName.bc
    name: AgentName = AgentName.bc
    lr_actor: float = 1e-3
    action_low_w: float = -6000.0  # as DDPGConfig: the engine-off band of the actor's range
    action_high_w: float | None = None  # None: the engine's P_max

    def __post_init__(self) -> None:
        super().__post_init__()
        _require(self.lr_actor > 0, f"agent.lr_actor must be > 0, got {self.lr_actor}")
        _require(not self.prioritized, "agent.prioritized: bc samples its (state, expert action) pairs uniformly")


# agents that train from the expert's actions (expert=dp|logged)
EXPERT_AGENTS = frozenset({AgentName.ddpg_expert, AgentName.bc})

AGENT_SCHEMAS: dict[AgentName, type[AgentConfig]] = {
    AgentName.ddpg: DDPGConfig, AgentName.ddpg_expert: DDPGExpertConfig, AgentName.dql: DQLConfig,
    AgentName.bc: BCConfig}


@dataclass
class EnvConfig:
    """Observation features and reward scaling (hevems_cli.env.core), and the training signal."""

    # the seed's state (Eq. 11); p_demand too generalised worse to unseen trips (docs/train.md, "The action")
    features: list[str] = field(default_factory=lambda: ["speed", "accel", "soc"])
    speed_scale_mps: float = 20.0
    accel_scale_mps2: float = 1.5
    soc_scale: float = 0.05  # SoC feature: (SoC - SoC_ref) / soc_scale
    p_demand_scale_w: float = 20000.0
    reward_scale_g: float = 1.0  # r = -cost_g / reward_scale_g
    dead_end_penalty_g: float = 200.0
    # training signal only (docs/train.md, "The training signal"; hevems_cli.env.shaping); the
    # env's reward is the seed's. lambda (g per unit SoC) = shaping_scale * value of: "engine"
    # (Q * V_oc at the engine's best efficiency: vehicle data only), "dp" (slope of DP's
    # fuel-final-SoC curve of the cycle), "equivalence" (the 30 % constant of hevems_cli.metrics)
    shaping: Shaping = Shaping.feedback
    shaping_value: ShapingValue = ShapingValue.engine
    shaping_scale: float = 1.0
    # shaping=feedback (default): the price of charge rises below the target as in adaptive ECMS,
    # lambda(SoC) = lambda + k_p (target - SoC), target = problem.soc_ref + shaping_soc_offset
    # (above SoC_ref, so the seed's delta term below SoC_ref is seldom paid); measured in
    # docs/train.md, "Charge-sustaining agents"
    shaping_k_p_g: float = 2000.0  # g per unit SoC per unit SoC (A-ECMS's own gain, controller=ecms)
    shaping_soc_offset: float = 0.0075
    # the action (docs/train.md, "The action"): power (the seed's: the requested engine power) or
    # equivalence (a in [-1, 1] sets lambda = lambda_0 (1 + equivalence_span a), lambda_0 the
    # vehicle's engine_g_per_soc; the model's ECMS argmin over a grid of equivalence_grid_w picks
    # the engine power). The span is +-30 %: every price the default signal asks for between SoC
    # 0.55 and 0.66, and the actor's errors and noise cost a third of what they cost with +-100 %
    # (docs/train.md, "The span of the price")
    action: ActionKind = ActionKind.equivalence
    equivalence_span: float = 0.3
    equivalence_grid_w: float = 250.0
    # the driver model and SDP of the opt-in features p_end, sdp_price and of shaping=sdp
    # (hevems_cli.env.features; `hev sdp`'s defaults and cache): unused otherwise
    driver: DriverConfig = field(default_factory=DriverConfig)
    sdp: SDPGridConfig = field(default_factory=lambda: SDPGridConfig(plots=False, progress=False),
                               metadata={"resume": ("progress", "plots", "cache", "cache_dir")})

    def __post_init__(self) -> None:
        _require(self.reward_scale_g > 0, f"env.reward_scale_g must be > 0, got {self.reward_scale_g}")
        _require(self.shaping_scale >= 0.0, f"env.shaping_scale must be >= 0, got {self.shaping_scale}")
        _require(self.shaping_k_p_g >= 0.0, f"env.shaping_k_p_g must be >= 0, got {self.shaping_k_p_g}")
        _require(0.0 < self.equivalence_span <= 1.0,
                 f"env.equivalence_span must lie in (0, 1], got {self.equivalence_span}")
        _require(self.equivalence_grid_w > 0.0, f"env.equivalence_grid_w must be > 0, got {self.equivalence_grid_w}")
        _require(abs(self.shaping_soc_offset) < 0.2,
                 f"env.shaping_soc_offset must lie in (-0.2, 0.2), got {self.shaping_soc_offset}")


@dataclass
class ExpertConfig:
    """Where ddpg_expert's expert actions come from: `dp` (DP on each training cycle, cached),
    `logged` (a log's engine-power channel, per step the mean of the step's two samples) or `sdp`
    (the SDP's causal controller on each training cycle: `driver` and `sdp` as `hev sdp`'s nodes,
    None unless expert=sdp, whose conf/expert/sdp.yaml gives them their schemas' defaults)."""

    source: ExpertSource = ExpertSource.dp
    channel: str = "p_engine_w"
    driver: DriverConfig | None = None
    # how the SDP runs and where it caches does not change what is learned
    sdp: SDPGridConfig | None = field(default=None, metadata={"resume": ("progress", "plots", "cache", "cache_dir")})

    def __post_init__(self) -> None:
        if self.source == ExpertSource.sdp:
            _require(self.driver is not None and self.sdp is not None,
                     "expert.source=sdp needs the expert.driver and expert.sdp nodes (expert=sdp gives them)")


@dataclass
class TrainLoopConfig:
    episodes: int = field(default=96, metadata=FREE)
    cycles: list[str] = field(default_factory=list)  # names as for `cycle=`; empty: the `cycle` node
    num_envs: int = 8  # episodes stepped at once by the vectorised core
    # stop after S s (at an episode boundary), checkpoint, resumable
    max_wall_s: float | None = field(default=None, metadata=FREE)
    checkpoint_every: int = field(default=50, metadata=FREE)  # episodes
    # training episodes start at SoC_0 + U(-spread, spread) (0: all at SoC_0; evaluation always at SoC_0)
    soc_initial_spread: float = 0.1
    # greedy evaluation of the actor on the training cycles every N episodes
    eval_every: int = field(default=1, metadata=FREE)
    log_every: int = field(default=10, metadata=FREE)  # MLflow flush every N episodes (step = episode)
    threads: int = field(default=1, metadata=FREE)  # torch CPU threads
    catalog_dir: str = field(default="data/catalog", metadata=FREE)
    soc_correction: SocCorrection = SocCorrection.dp  # dp: DP's fuel-final-SoC curve; equivalence: constant
    soc_correction_span: float = 0.1  # the DP curve is sampled over SoC_0 +- span
    soc_correction_points: int = 9
    plots: bool = field(default=True, metadata=FREE)
    # the deployed policy: the network at the end of training (last), or the one of the greedy
    # evaluation with the smallest gap to DP (best) or the smallest Eq. 10 cost (best_cost) among
    # those ending within +-0.02 of SoC_0 on every training cycle (the last when none did;
    # docs/train.md, "Outputs")
    deploy: Deploy = field(default=Deploy.last, metadata=FREE)
    # with a `split`: also score the deployed policy on the split's held-out trips (summary keys
    # held_out.*, what `optimized_metric` of a search reads; docs/train.md, "Hyper-parameter search")
    held_out_eval: bool = field(default=False, metadata=FREE)

    def __post_init__(self) -> None:
        _require(self.episodes >= 1, f"train.episodes must be >= 1, got {self.episodes}")
        _require(self.num_envs >= 1, f"train.num_envs must be >= 1, got {self.num_envs}")
        for key in ("checkpoint_every", "eval_every", "log_every"):
            _require(getattr(self, key) >= 1, f"train.{key} must be >= 1, got {getattr(self, key)}")
        _require(0.0 <= self.soc_initial_spread < 0.3,
                 f"train.soc_initial_spread must lie in [0, 0.3), got {self.soc_initial_spread}")
        _require(self.max_wall_s is None or self.max_wall_s >= 0, f"train.max_wall_s must be >= 0, got {self.max_wall_s}")


@dataclass
class TrainConfig:
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    cycle: CycleConfig = field(default_factory=CycleConfig)
    problem: ProblemConfig = field(default_factory=ProblemConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig, metadata=FREE)
    seed: int = 0
    agent: AgentConfig = MISSING  # DDPGConfig | DDPGExpertConfig | DQLConfig, chosen by agent=NAME
    env: EnvConfig = field(default_factory=EnvConfig)
    train: TrainLoopConfig = field(default_factory=TrainLoopConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    # the expert's and the reference's DP; how it runs and where it caches does not change what is learned
    dp: DPGridConfig = field(default_factory=DPGridConfig,
                             metadata={"resume": ("progress", "plots", "cache", "cache_dir")})
    resume: str | None = field(default=None, metadata=FREE)  # a train run id or output dir: continue from its last checkpoint
    # split=NAME (conf/split/): train on the split's `train` trips (instead of train.cycles); the
    # trips themselves are what is learned (train.cycles), the node is free
    split: SplitConfig | None = field(default=None, metadata=FREE)
    # the summary key a sweeper minimises or maximises (hydra/sweeper=optuna; docs/train.md)
    optimized_metric: str | None = field(default=None, metadata=FREE)

    def __post_init__(self) -> None:
        check_problem_window(self.vehicle, self.problem)


def resume_free_keys(cfg) -> set[str]:
    """Dotted config keys a resumed run may change (a key also frees everything below it), from
    the fields' `resume` metadata of the config object's own classes."""
    out: set[str] = set()
    for f in dataclasses.fields(cfg):
        mark = f.metadata.get("resume")
        value = getattr(cfg, f.name)
        if mark == "free":
            out.add(f.name)
        elif isinstance(mark, tuple):
            out.update(f"{f.name}.{k}" for k in mark)
        elif dataclasses.is_dataclass(value):
            out.update(f"{f.name}.{k}" for k in resume_free_keys(value))
    return out


# Keys the schema gained after checkpoint format 2, each with the value that does what hev did before
# the key existed: a checkpoint written before then lacks them and resumes as if it held that value.
# History, not defaults (docs/ARCHITECTURE.md, "Where defaults live"): written out, never derived from
# the schema, because what an older hev did does not move when a default does (were n_step's default
# 3 one day, an old checkpoint still learned with one-step targets). Today every value is also the
# key's default, so a default run resumes such a checkpoint (tests/integration/test_train.py checks both).
ADDED_SINCE_CHECKPOINT_FORMAT_2: dict[str, object] = {
    "agent.n_step": 1,
    "agent.action_search": 0,
    "agent.action_search_weight": 1.0,
    "agent.low_power_share": 0.0,
    "agent.uniform_eps_start": 0.0,
    "agent.uniform_eps_end": 0.0,
    "agent.uniform_eps_decay_fraction": 0.3,
    "agent.twin_critics": False,
    "agent.target_noise_std": 0.0,
    "agent.target_noise_clip": 0.5,
    "agent.policy_delay": 1,
    "agent.critic_loss": "mse",
    # env.driver / env.sdp (the SDP of the opt-in features and shaping=sdp): unused before they
    # existed, so any value did what hev did; these are the values they came with
    "env.driver.trips": [],
    "env.driver.split": "leave_vehicles_out",
    "env.driver.catalog_dir": "data/catalog",
    "env.driver.kind": "vp",
    "env.driver.speed_step_mps": 2.0,
    "env.driver.speed_max_mps": 36.0,
    "env.driver.power_step_w": 4000.0,
    "env.driver.power_max_w": 20000.0,
    "env.driver.accel_step_mps2": 0.5,
    "env.driver.accel_max_mps2": 2.5,
    "env.driver.alpha": 1.0,
    "env.sdp.soc_min": 0.2,
    "env.sdp.soc_max": 0.9,
    "env.sdp.soc_step": 0.005,
    "env.sdp.pe_step_w": 1000.0,
    "env.sdp.pe_max_w": None,
    "env.sdp.keyoff_soc": None,
    "env.sdp.keyoff_g_per_soc": 365.0,
    "env.sdp.keyoff_weight_g": 1.0e4,
    "env.sdp.unservable_g": 1.0e4,
    "env.sdp.tol_g": 0.1,
    "env.sdp.max_iterations": 20000,
    "env.sdp.kernel": "numba",
    "env.sdp.policy": "reminimise",
}


def register_agent_schemas(cs: ConfigStore | None = None) -> None:
    """`schema/agent/NAME`: what `conf/agent/NAME.yaml` extends."""
    cs = cs or ConfigStore.instance()
    for name, schema in AGENT_SCHEMAS.items():
        cs.store(group="schema/agent", name=name.value, node=schema)


register_agent_schemas()  # on import, like configs.register_configs imports every stage's schema

SCHEMA = TrainConfig
