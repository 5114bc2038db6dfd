# The seed's modified DDPG: DDPG guided by expert actions (expert=dp|logged) in training only.
# Each guidance piece can be switched off: expert_eps0=0 (epsilon-mixing), expert_noise_std=0
# (noise around the expert), expert_preload=false, bc_weight=0 (behaviour cloning).
defaults:
  - /schema/agent/ddpg_expert@_here_  # hevems_cli.configs.train: the DDPGExpertConfig schema
  - _self_

name: ddpg_expert
expert_eps0: 1.0
expert_eps_base: 0.001
expert_eps_decay: true
expert_noise_std: 0.25
expert_preload: true
bc_weight: 1.0
