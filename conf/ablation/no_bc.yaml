# @package _global_
# ddpg_expert with one guidance piece off: no behaviour-cloning term in the actor loss.
# hev train agent=ddpg_expert +ablation=no_bc (hev experiment reproduce: the ablation step)
agent:
  bc_weight: 0.0
