# The quick profile: the same pipeline with a tiny budget, for CI and a first look (< 10 minutes on
# 2 cores). Nothing here is a result: 8 episodes learn little. make reproduce-quick
name: quick
out: outputs/reproduce-quick
eval_cycles: [cycle2, udds]
seeds: [0]
experts: []  # the full profile's expert=sdp agents are left to `make reproduce` (CI's budget)
stage_overrides:
  dp: [dp.soc_step=0.002, dp.pe_step_w=1000]
  train: [dp.soc_step=0.002, dp.pe_step_w=1000, train.soc_correction_points=3]
  eval: [eval.dp.soc_step=0.002, eval.dp.pe_step_w=1000, eval.curve_min_points=5]
budgets:
  demo:
    overrides: [experiment=demo, train.episodes=8]
    episodes: 8
    seeds: [0]
  paper:
    overrides: [experiment=paper, train.episodes=3]
    episodes: 3
    seeds: [0]
    cut: "quick profile: experiment=paper trains 3 of the seed's 1000 episodes, 1 seed"
ablations:
  seeds: [0]
sensitivity:
  agents: [ddpg_expert]
  variants: [voc150, soc_ref07]  # the seed's two inconsistencies; mass +/-10 % in the full profile
multi_trip:
  agents: [ddpg_expert]
  seeds: [0]
  overrides: [train.episodes=4]
  max_heldout: 2
  max_train_trips: 4
humanlike:
  enabled: false  # 10 SDP solves and 6 trainings: `make reproduce` only (CI's budget)
peers:
  quick: true
  episodes: 0  # --quick's own (3)
  cut: ""
write_docs: false
# the estimate on the coarse grids above (measured: one quick run at load ~5, 3 other sessions)
cost:
  dp_s: 10
  eval_cycle_s: 20
  trip_cache_s: 5
