"""The RL environment over the shared powertrain model: a vectorised numba core, reward shaping as
a wrapper of it (`shaping`), and a gymnasium wrapper (see `core` for the observation, action,
reward and projection)."""

from hevems_cli.env.core import (
    DEFAULT_FEATURES,
    FEATURES,
    ObsSpec,
    TrainingSet,
    VecEnv,
    obs_spec,
    observe_batch,
    play_open_loop,
    run_open_loop,
)
from hevems_cli.env.gym_env import HevEnv
from hevems_cli.env.shaping import ShapedEnv, shape, shaped_reward, shaping_g_per_soc

__all__ = ["DEFAULT_FEATURES", "FEATURES", "HevEnv", "ObsSpec", "ShapedEnv", "TrainingSet", "VecEnv", "obs_spec",
           "observe_batch", "play_open_loop", "run_open_loop", "shape", "shaped_reward", "shaping_g_per_soc"]
