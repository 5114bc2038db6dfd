"""`hev train`: DDPG, expert-guided ("modified") DDPG and DQL (docs/train.md).

`agent` is one typed dataclass for all three algorithms (the YAML of `conf/agent/NAME.yaml`
chooses values); the seed's values are `conf/experiment/paper.yaml`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hevems_cli.configs.common import CycleConfig, ProblemConfig, TrackingConfig, VehicleConfig
from hevems_cli.configs.dp import DPGridConfig


@dataclass
class AgentConfig:
    """Hyperparameters of one agent. `name`: ddpg | ddpg_expert | dql."""

    name: str = "ddpg_expert"
    hidden: list[int] = field(default_factory=lambda: [64, 64])
    lr_actor: float = 1e-3  # DDPG actor
    lr_critic: float = 1e-3  # DDPG critic; DQL's Q-network
    gamma: float = 0.0  # the seed's 0.95 is experiment=paper; docs/train.md ("Discount") says why 0
    batch_size: int = 64
    memory_size: int = 100000  # replay capacity (expert transitions are kept on top of it)
    learning_starts: int = 256  # transitions stored before the first update
    updates_per_step: float = 0.25  # gradient updates per environment transition
    tau: float = 0.005  # soft target update (DDPG; DQL when target_update_every = 0)
    grad_clip: float = 10.0  # max gradient norm (0: off)
    # action space (W): requests <= 0 are engine off; a negative low bound gives "off" a band of
    # the actor's range instead of one point at the edge of its tanh; engine-on requests start at
    # p_on_min_w (DDPG: a gap in the actor's map; DQL: the first level above 0)
    action_low_w: float = -6000.0
    action_high_w: float | None = None  # None: the engine's P_max
    p_on_min_w: float = 5000.0
    # exploration noise (DDPG): gaussian | ou; std as a fraction of the half action range,
    # linearly from noise_std to noise_std_final over training
    noise: str = "gaussian"
    noise_std: float = 0.2
    noise_std_final: float = 0.05
    ou_theta: float = 0.15
    # replay: uniform or prioritised (sum tree, importance weights annealed from per_beta0 to 1)
    prioritized: bool = False
    per_alpha: float = 0.6
    per_beta0: float = 0.4
    per_eps: float = 1e-3
    # DQL: Q-network over n_actions engine powers: 0 and n_actions - 1 levels evenly spaced on
    # [p_on_min_w, P_max] (p_on_min_w = 0: evenly on [0, P_max]); epsilon-greedy
    n_actions: int = 24
    eps_start: float = 1.0
    eps_end: float = 0.02
    eps_decay_fraction: float = 0.3  # fraction of training over which epsilon falls linearly
    target_update_every: int = 0  # DQL hard target copy every N updates (0: soft updates with tau)
    double_q: bool = True
    # expert guidance (ddpg_expert only; each piece can be switched off for ablation)
    expert_eps0: float = 1.0  # epsilon-mixing: P(execute the expert's action) = eps0 * base^p (0: off)
    expert_eps_base: float = 0.001  # the seed's 1 * 0.001^t, t = p = fraction of training done
    expert_eps_decay: bool = True  # false: epsilon stays eps0 (eps0 = 1: the expert drives throughout)
    expert_noise_std: float = 0.25  # exploration noise around the expert's action when it is executed (0: off)
    expert_preload: bool = True  # expert episodes preloaded into replay (kept, never overwritten)
    bc_weight: float = 1.0  # behaviour-cloning term in the actor loss (0: off)
    bc_decay: bool = True  # scale the BC weight with the same epsilon schedule
    bc_q_filter: bool = True  # clone only where the critic rates the expert's action higher


@dataclass
class EnvConfig:
    """Observation features and reward scaling (hevems_cli.env.core)."""

    features: list[str] = field(default_factory=lambda: ["speed", "accel", "soc", "p_demand"])
    speed_scale_mps: float = 20.0
    accel_scale_mps2: float = 1.5
    soc_scale: float = 0.05  # SoC feature: (SoC - SoC_ref) / soc_scale
    p_demand_scale_w: float = 20000.0
    reward_scale_g: float = 1.0  # r = -cost_g / reward_scale_g
    dead_end_penalty_g: float = 200.0
    # training signal only (docs/train.md, "The training signal"); the env's reward is the seed's.
    # ecms: r + lambda * (SoC_{k+1} - SoC_k) / reward_scale_g, the change of stored charge at its
    # fuel price; potential: r + gamma Phi(s') - Phi(s), Phi = lambda (SoC - SoC_ref) (Ng et al.
    # 1999); none: the seed's reward exactly. lambda (g per unit SoC) = shaping_scale * value of:
    # "engine" (Q * V_oc at the engine's best efficiency: vehicle data only), "dp" (slope of DP's
    # fuel-final-SoC curve of the cycle), "equivalence" (the 30 % constant of hevems_cli.metrics)
    shaping: str = "ecms"
    shaping_value: str = "engine"
    shaping_scale: float = 0.95


@dataclass
class ExpertConfig:
    """Where ddpg_expert's expert actions come from: `dp` (DP on each training cycle, cached) or
    `logged` (a log's engine-power channel, per step the mean of the step's two samples)."""

    source: str = "dp"
    channel: str = "p_engine_w"


@dataclass
class TrainLoopConfig:
    episodes: int = 96
    cycles: list[str] = field(default_factory=list)  # names as for `cycle=`; empty: the `cycle` node
    num_envs: int = 8  # episodes stepped at once by the vectorised core
    max_wall_s: float | None = None  # stop after S s (at an episode boundary), checkpoint, resumable
    checkpoint_every: int = 50  # episodes
    # training episodes start at SoC_0 + U(-spread, spread) (0: all at SoC_0; evaluation always at SoC_0)
    soc_initial_spread: float = 0.1
    eval_every: int = 1  # greedy evaluation of the actor on the training cycles every N episodes
    log_every: int = 10  # MLflow flush every N episodes (metrics keep step = episode)
    threads: int = 1  # torch CPU threads
    catalog_dir: str = "data/catalog"
    soc_correction: str = "dp"  # dp: DP's fuel-final-SoC curve; equivalence: constant factor
    soc_correction_span: float = 0.1  # the DP curve is sampled over SoC_0 +- span
    soc_correction_points: int = 9
    plots: bool = True


@dataclass
class TrainConfig:
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    cycle: CycleConfig = field(default_factory=CycleConfig)
    problem: ProblemConfig = field(default_factory=ProblemConfig)
    tracking: TrackingConfig = field(default_factory=TrackingConfig)
    seed: int = 0
    agent: AgentConfig = field(default_factory=AgentConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    train: TrainLoopConfig = field(default_factory=TrainLoopConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    dp: DPGridConfig = field(default_factory=DPGridConfig)  # the expert's and the reference's DP
    resume: str | None = None  # a train run id or output dir: continue from its last checkpoint


SCHEMA = TrainConfig
