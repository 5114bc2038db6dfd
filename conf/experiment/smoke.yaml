# @package _global_
# CI smoke: seconds, not a result. hev train experiment=smoke [agent=...]
agent:
  hidden: [16, 16]
  batch_size: 32
  learning_starts: 64
  updates_per_step: 0.05
train:
  episodes: 2
  num_envs: 2
  checkpoint_every: 2
  soc_correction_points: 3
dp:
  soc_step: 0.002
  pe_step_w: 1000.0
  progress: false
