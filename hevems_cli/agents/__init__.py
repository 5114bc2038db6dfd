"""Agents from scratch in PyTorch behind one protocol (`base.Agent`: DDPG, expert-guided DDPG,
DQL), replay, the training loop (`loop`, `callbacks`, `train`), checkpoints, and the deployed
policy: `load_policy(run_id_or_dir) -> Policy` with `Policy.engine_power_w(steps, k, soc)`."""

from hevems_cli.agents.policy import Policy, load_policy

__all__ = ["Policy", "load_policy"]
