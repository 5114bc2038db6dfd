# @package _global_
# ddpg_expert with one guidance piece off: epsilon-mixing off (the expert's action is never executed).
# hev train agent=ddpg_expert +ablation=no_eps (hev experiment reproduce: the ablation step)
agent:
  expert_eps0: 0.0
