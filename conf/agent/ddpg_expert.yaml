# The seed's modified DDPG: DDPG guided by expert actions (expert=dp|logged) in training only.
# Each guidance piece can be switched off: expert_eps0=0 (epsilon-mixing), expert_noise_std=0
# (noise around the expert), expert_preload=false, bc_weight=0 (behaviour cloning).
# Every value is the DDPGExpertConfig schema's default (docs/ARCHITECTURE.md, "Where defaults live").
defaults:
  - /schema/agent/ddpg_expert@_here_  # hevems_cli.configs.train: the DDPGExpertConfig schema
  - _self_
