# Deep Q-learning over n_actions engine-power levels (0, then n_actions - 1 levels on [p_on_min_w, P_max]), epsilon-greedy, target network.
defaults:
  - /schema/agent/dql@_here_  # hevems_cli.configs.train: the DQLConfig schema
  - _self_

name: dql
n_actions: 24
eps_start: 1.0
eps_end: 0.02
eps_decay_fraction: 0.5
double_q: true
