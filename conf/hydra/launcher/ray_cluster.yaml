# @package hydra.launcher
# A Ray cluster through the Ray launcher (optional extra: pip install -e ".[cluster]"). Start the
# cluster first (`ray start --head` on one machine, `ray start --address=HEAD:6379` on the others),
# then from the head, in a folder every node sees at the same path (a shared file system: each job
# runs in the launcher's working directory, with its MLFLOW_* and HEV_* variables):
#   MLFLOW_TRACKING_URI=http://mlflow-host:5000 hev train -m hydra/launcher=ray_cluster \
#       agent=ddpg,ddpg_expert,dql seed=0,1,2
# hydra.launcher.ray.init.address=null starts a local Ray instead (a one-machine test).
defaults:
  - ray
  - _self_

ray:
  init:
    address: auto
  remote:
    num_cpus: 1
    # a job whose worker dies (killed, out of memory, its node lost) is not re-run by Ray (Ray's
    # default is 3 re-runs, from episode 0, into the same job folder, each with a run of its own):
    # it ends FAILED with its MLflow run, the other jobs go on, the sweep exits 1; continue it from
    # its last checkpoint with `hev train ... resume=<its job folder>` (tests/integration/test_ray_cluster.py)
    max_retries: 0
