# @package _global_
# ddpg_expert with one guidance piece off: no exploration noise around the expert's action.
# hev train agent=ddpg_expert +ablation=no_noise (hev experiment reproduce: the ablation step)
agent:
  expert_noise_std: 0.0
