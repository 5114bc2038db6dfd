# hev sdp [driver.trips=[...] | driver.split=NAME] [cycle=NAME] [sdp.soc_step=0.005 sdp.pe_step_w=1000 sdp.policy=reminimise|table]
defaults:
  - schema/sdp@_global_
  - hydra: default
  - vehicle: prius
  - cycle: udds
  - _self_

hydra:
  job:
    name: sdp
