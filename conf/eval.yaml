# hev eval CYCLE [eval.runs=[RUN_ID_OR_PATH,...]] [driver.* sdp.*] [hydra.run.dir=DIR]
# Trained policies (default: the latest finished train run of each agent), DP and the baselines
# (rule, ecms, sdp: driver.*/sdp.* as in `hev sdp`) on one cycle; metrics, figures and report.md (docs/eval.md).
defaults:
  - schema/eval@_global_
  - hydra: default
  - vehicle: prius
  - cycle: cycle2
  - split: null
  - _self_
  # a cross-validated study (conf/study/NAME.yaml: its split and folds; docs/study.md)
  - study: null

hydra:
  job:
    name: eval
