"""Agents from scratch in PyTorch (DDPG, expert-guided DDPG, DQL), replay, the training loop, and
the deployed policy: `load_policy(run_id_or_dir) -> Policy` with `Policy.engine_power_w(steps, k, soc)`."""

from hevems_cli.agents.policy import Policy, load_policy

__all__ = ["Policy", "load_policy"]
