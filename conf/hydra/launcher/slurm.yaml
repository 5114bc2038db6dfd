# @package hydra.launcher
# SLURM through the submitit launcher (optional extra: pip install -e ".[cluster]"). One SLURM job per
# sweep job; the sweep dir and the MLflow store must be reachable from every node (docs/train.md):
#   MLFLOW_TRACKING_URI=http://mlflow-host:5000 hev train -m hydra/launcher=slurm \
#       hydra.launcher.partition=cpu agent=ddpg,ddpg_expert,dql seed=0,1,2
defaults:
  - submitit_slurm
  - _self_

timeout_min: 240
nodes: 1
tasks_per_node: 1
cpus_per_task: 1  # training is single-threaded (train.threads=1); more cores = more jobs, not faster jobs
mem_gb: 4
array_parallelism: 64
