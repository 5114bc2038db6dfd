# Behaviour cloning of the expert (expert=dp|logged): DDPG's actor regressing the expert's action on
# the expert's own states; the reference point for expert guidance (hev bench convergence).
# Every value is the BCConfig schema's default (docs/ARCHITECTURE.md, "Where defaults live").
defaults:
  - /schema/agent/bc@_here_  # hevems_cli.configs.train: the BCConfig schema
  - _self_
