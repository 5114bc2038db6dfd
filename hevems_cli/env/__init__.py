"""The RL environment over the shared powertrain model: a vectorised numba core and a gymnasium
wrapper (see `core` for the observation, action, reward and projection)."""

from hevems_cli.env.core import (
    DEFAULT_FEATURES,
    FEATURES,
    ObsSpec,
    TrainingSet,
    VecEnv,
    obs_spec,
    observe_batch,
    run_open_loop,
)
from hevems_cli.env.gym_env import HevEnv

__all__ = ["DEFAULT_FEATURES", "FEATURES", "HevEnv", "ObsSpec", "TrainingSet", "VecEnv", "obs_spec",
           "observe_batch", "run_open_loop"]
