# @package _global_
# The seed's SoC_ref of Eq. 10 (0.7, its Sec. 2.3) instead of ours (0.6 = SoC_0); SoC_0 stays 0.6.
# hev train|eval +sensitivity=soc_ref07
problem:
  soc_ref: 0.7
