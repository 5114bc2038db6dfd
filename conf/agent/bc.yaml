# Behaviour cloning of the expert (expert=dp|logged): DDPG's actor regressing the expert's action on
# the expert's own states; the reference point for expert guidance (hev bench convergence).
defaults:
  - /schema/agent/bc@_here_  # hevems_cli.configs.train: the BCConfig schema
  - _self_

name: bc
