# @package _global_
# A cross-validated study over the 3 folds of conf/split/kfold_households.yaml (docs/study.md):
#   hev train -m study=kfold3 agent=ddpg_expert,ddpg,dql seed=0,1   # folds x agents x seeds
#   hev eval -m study=kfold3                                         # each fold's policies on its trips
# The eval sweep ends with study.md / study.png in its sweep dir (per method: median, worst and
# spread over folds and seeds). Only Hydra's sweep settings: any launcher (hydra/launcher=...) runs it.
defaults:
  - override /split: kfold_households

hydra:
  sweeper:
    params:
      split.fold: 0,1,2
  callbacks:
    study_report:
      _target_: hevems_pipelines.study.StudyReport
