# hev simulate cycle=NAME controller=rule
defaults:
  - schema/simulate@_global_
  - hydra: default
  - vehicle: prius
  - cycle: udds
  - controller: rule
  - _self_

hydra:
  job:
    name: simulate
