# @package _global_
# Hyper-parameter search for the default agent (ddpg_expert) with Optuna (pip install -e ".[search]";
# docs/train.md, "Hyper-parameter search"):
#   hev train -m experiment=search hydra.sweeper.n_trials=20 hydra.sweeper.n_jobs=2
# Each trial trains on fold 0's training households of conf/split/kfold_households.yaml and is scored on
# its held-out households' trips (train.held_out_eval): the objective is their median Eq. 10 cost
# (optimized_metric=held_out.median_pct_of_dp maximises the median % of DP instead). The ranges are
# around the hand-tuned defaults (hevems_cli/configs/train.py), each a factor 3-4 either way.
defaults:
  - override /hydra/sweeper: optuna
  - override /split: kfold_households

train:
  held_out_eval: true
optimized_metric: held_out.median_cost_total

hydra:
  sweeper:
    params:
      agent.lr_actor: tag(log, interval(3e-4, 3e-3))
      agent.lr_critic: tag(log, interval(3e-4, 3e-3))
      agent.noise_std: interval(0.05, 0.4)
      env.shaping_k_p_g: tag(log, interval(500, 8000))
