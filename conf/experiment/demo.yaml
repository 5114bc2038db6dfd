# @package _global_
# What `make demo` trains per agent on cycle1: ~1 minute each on the 2-core machine (BENCHMARKS.md,
# "hev bench train"), a result and not a smoke test. hev train experiment=demo agent=NAME cycle=cycle1
# No wall-clock cap: the result must not depend on how busy the machine is (train.max_wall_s=S
# stops at a round boundary, resumable).
train:
  episodes: 48
  eval_every: 8
  checkpoint_every: 16
