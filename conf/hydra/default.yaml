# Hydra's own settings shared by every stage: outputs under the working directory,
# no chdir, the MLflow parent-run callback for multiruns.
run:
  dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S-%f}
sweep:
  dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S-%f}
  subdir: ${hydra:job.num}
job:
  chdir: false
callbacks:
  mlflow_parent:
    _target_: hevems_cli.tracking.MultirunParentCallback
