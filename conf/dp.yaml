# hev dp cycle=NAME [dp.soc_step=0.001 dp.pe_step_w=500 dp.terminal=hard|soft|free dp.tradeoff=true]
defaults:
  - schema/dp@_global_
  - hydra: default
  - vehicle: prius
  - cycle: udds
  - _self_

hydra:
  job:
    name: dp
