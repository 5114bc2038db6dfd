"""`agent.name` -> the class behind it. A new algorithm: its config dataclass in
`hevems_cli.configs.train` (+ `conf/agent/NAME.yaml`), a class with the `Agent` protocol, one line here.
`ddpg` and `ddpg_expert` are both `td3.TD3`: their configs' settings make the difference."""

from __future__ import annotations

from hevems_cli.agents.base import Agent, is_guided
from hevems_cli.agents.bc import BC
from hevems_cli.agents.dql import DQL
from hevems_cli.agents.td3 import TD3
from hevems_cli.configs.train import AGENT_SCHEMAS, AgentConfig, AgentName
from hevems_cli.errors import HevError

__all__ = ["AGENTS", "is_guided", "make_agent"]

AGENTS: dict[AgentName, type] = {AgentName.ddpg: TD3, AgentName.ddpg_expert: TD3, AgentName.dql: DQL,
                                 AgentName.bc: BC}


def make_agent(agent_cfg: AgentConfig, obs_dim: int, pe_max_w: float, num_envs: int,
               equivalence: bool = False) -> Agent:
    """The agent; `equivalence`: its action is the env's equivalence action (hevems_cli.env.factor_action)."""
    name = AgentName(agent_cfg.name)
    if not isinstance(agent_cfg, AGENT_SCHEMAS[name]):
        raise HevError(f"agent.name: '{name.value}' needs a {AGENT_SCHEMAS[name].__name__}, "
                       f"got {type(agent_cfg).__name__}")
    try:
        return AGENTS[name](agent_cfg, obs_dim, pe_max_w, num_envs, equivalence)
    except ValueError as exc:  # the action map's bounds against the engine
        raise HevError(str(exc)) from exc
