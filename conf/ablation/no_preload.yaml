# @package _global_
# ddpg_expert with one guidance piece off: no expert episodes preloaded into replay.
# hev train agent=ddpg_expert +ablation=no_preload (hev experiment reproduce: the ablation step)
agent:
  expert_preload: false
