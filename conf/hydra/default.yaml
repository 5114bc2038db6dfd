# Hydra's own settings shared by every stage: outputs under the working directory,
# no chdir, the MLflow parent-run callback and the failed-job count for multiruns.
run:
  dir: outputs/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S-%f}
sweep:
  dir: multirun/${hydra.job.name}/${now:%Y-%m-%d_%H-%M-%S-%f}
  subdir: ${hydra:job.num}
job:
  chdir: false
callbacks:
  mlflow_parent:
    _target_: hevems_cli.tracking.sweep.MultirunParentCallback
  # after the parent run is closed: count the failed jobs (run_hydra exits 1 when any failed)
  sweep_outcome:
    _target_: hevems_cli.tracking.sweep.SweepOutcome
  # hydra/launcher=ray_cluster: the Ray launcher's stop on SIGTERM/SIGINT (pipelines/ray_launcher.py)
  ray_stop:
    _target_: hevems_pipelines.ray_launcher.RayStop
