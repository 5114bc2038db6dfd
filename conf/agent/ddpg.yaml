# Conventional DDPG: actor/critic, target networks with soft updates, Gaussian (or OU) noise.
# Every value is the DDPGConfig schema's default (docs/ARCHITECTURE.md, "Where defaults live").
defaults:
  - /schema/agent/ddpg@_here_  # hevems_cli.configs.train: the DDPGConfig schema
  - _self_
