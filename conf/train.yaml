# hev train agent=ddpg|ddpg_expert|dql cycle=NAME seed=N train.episodes=N [expert=dp|logged]
#           [train.cycles=[A,B]] [train.max_wall_s=S] [resume=RUN_ID_OR_DIR] [experiment=paper|demo|smoke]
# hev train -m agent=ddpg,ddpg_expert,dql seed=0,1,2
#   joblib launcher: one job per CPU core (n_jobs=-1, each job trains with train.threads=1 torch thread);
#   hydra/launcher=basic: sequential; hydra/launcher=slurm|ray: see docs/train.md
defaults:
  - schema/train@_global_
  - hydra: default
  - vehicle: prius
  - cycle: udds
  - agent: ddpg_expert
  - expert: dp
  - split: null
  - _self_
  # a cross-validated study (conf/study/NAME.yaml: its split and folds; docs/study.md)
  - study: null
  - experiment: null
  # what an experiment sets for one algorithm only (conf/experiment_agent/EXPERIMENT_AGENT.yaml)
  - optional experiment_agent@agent: ${experiment}_${agent}
  - override hydra/launcher: joblib

hydra:
  job:
    name: train
