# Conventional DDPG: actor/critic, target networks with soft updates, Gaussian (or OU) noise.
defaults:
  - /schema/agent/ddpg@_here_  # hevems_cli.configs.train: the DDPGConfig schema
  - _self_

name: ddpg
noise: gaussian
noise_std: 0.2
noise_std_final: 0.05
