# @package _global_
# Adaptive ECMS (docs/controllers.md): hev simulate cycle=NAME controller=ecms [ecms.*].
# Its parameters live under `ecms` (schema: hevems_cli.configs.simulate.EcmsConfig); only the
# controller's name is set here (every `ecms` value is the schema's default).
controller:
  name: ecms
