# @package _global_
# The seed's settings (Chen et al., Sec. 3.3 and Eq. 10-12): learning rate 0.001, discount 0.95,
# 1000 episodes, replay memory 2000, batch 64, epsilon 1 * 0.001^t; state (v, a, SoC); engine
# power in [0, 57] kW; the reward -(fuel + delta * dSoC^2) unshaped. Only what differs from our
# defaults (docs/train.md, "Defaults and the paper"): the learning rate, batch and state are ours
# too (tests/unit/test_config_defaults.py checks that experiment=paper composes to every seed value
# above). The seed does not give an update ratio or network sizes: ours are used.
# hev train experiment=paper agent=ddpg_expert cycle=cycle1
agent:
  gamma: 0.95
  memory_size: 2000
  p_on_min_w: 0.0  # no gap: every power in [0, 57] kW can be asked for. DDPG's low-power sliver and action search: conf/experiment_agent/paper_ddpg*.yaml
env:
  shaping: none
  action: power  # the seed's action: the engine power itself
train:
  episodes: 1000
  # one env, as the seed runs it: 8 lock-step envs from the same SoC_0 fill the seed's replay of 2000
  # with the last 250 s of the cycle 8 times over (docs/train.md, "The seed's settings": DQL probes)
  num_envs: 1
  soc_initial_spread: 0.0
  eval_every: 10
  checkpoint_every: 100
  # not a seed setting: deploy the charge-sustaining greedy evaluation with the smallest Eq. 10 cost
  # (the seed's objective) on the training cycle, not the network of episode 1000 (the level swings
  # by several points between evaluations; by the gap instead, seed 1 picked a policy running below
  # SoC_ref at 3.3x DP's cost; docs/train.md, "The seed's settings", 1000 episodes)
  deploy: best_cost
