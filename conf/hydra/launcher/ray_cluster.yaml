# @package hydra.launcher
# A Ray cluster through the Ray launcher (optional extra: pip install -e ".[cluster]"). Start the
# cluster first (`ray start --head` on one machine, `ray start --address=HEAD:6379` on the others),
# then from the head:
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
