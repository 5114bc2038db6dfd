# Deep Q-learning over n_actions engine-power levels (0, then n_actions - 1 levels on [p_on_min_w, P_max]), epsilon-greedy, target network.
# Every value is the DQLConfig schema's default (docs/ARCHITECTURE.md, "Where defaults live").
defaults:
  - /schema/agent/dql@_here_  # hevems_cli.configs.train: the DQLConfig schema
  - _self_
