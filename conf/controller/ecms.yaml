# @package _global_
# Adaptive ECMS (docs/controllers.md): hev simulate cycle=NAME controller=ecms [ecms.*].
# Its parameters live under `ecms` (schema: hevems_cli.configs.simulate.EcmsConfig); only the
# controller's name is set here.
controller:
  name: ecms
ecms:
  lambda0_source: vehicle   # vehicle | dp | value
  k_p: 2000.0
  soc_low: 0.5
  soc_high: 0.7
  k_window: 20000.0
  hard_window: false
  grid_step_w: 250.0
