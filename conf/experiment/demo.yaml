# @package _global_
# What `make demo` trains per agent on cycle1: ~1 minute each on the 2-core machine (BENCHMARKS.md,
# "hev bench train"), a result and not a smoke test. hev train experiment=demo agent=NAME cycle=cycle1
train:
  episodes: 48
  max_wall_s: 150  # a cap for a busy machine; the run stops at a round boundary, resumable
  eval_every: 8
  checkpoint_every: 16
