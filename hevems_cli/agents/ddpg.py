"""The old import path of DDPG's pieces (`hevems_cli.bench.eval` and
tests/integration/test_eval_pipeline.py import `Actor` from here): the networks are in
`agents.networks`, the action map in `agents.action_map`, and DDPG is the settings of
`agents.td3.TD3` (twin_critics=false, target_noise_std=0, policy_delay=1)."""

from hevems_cli.agents.action_map import ActionMap
from hevems_cli.agents.networks import SATURATION, TANH_AT_SATURATION, Actor, Critic, mlp, squash
from hevems_cli.agents.td3 import TD3

DDPG = TD3

__all__ = ["DDPG", "SATURATION", "TANH_AT_SATURATION", "TD3", "ActionMap", "Actor", "Critic", "mlp", "squash"]
