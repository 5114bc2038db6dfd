# hev experiment reproduce [--quick | --profile NAME] [--out DIR] [KEY=VALUE ...]
# The seed's experiments end to end (issue 11). This file holds every key with the full profile's
# values; conf/reproduce/NAME.yaml overrides them (quick: a tiny budget for CI and a first look).
# Each part is a `hev` stage call (Hydra multiruns over agents x seeds); a job whose summary.json and
# step.json (the hash of its arguments) exist is skipped when the command is run again.
name: full
out: outputs/reproduce
train_cycle: cycle1
dp_cycles: [udds, cycle1]
# the first is the unseen cycle of Table 3 (cycle2); udds carries Fig. 4/5. Not us06: the Prius
# cannot deliver its demand at 4 steps (t=573-577 s: 59-68 kW asked, 50-60 kW deliverable), so
# `hev eval cycle=us06` stops unless problem.trace_miss=true clips it (docs/dp.md)
eval_cycles: [cycle2, udds, hwfet, wltc_class3b, la92]
agents: [ddpg_expert, ddpg, dql]
seeds: [0, 1, 2]
# extra experts (conf/expert/NAME.yaml, e.g. [sdp]): the agents of `agents` that learn from an expert
# (ddpg_expert, bc) are trained once more with each, on train_cycle at the demo budget and seeds, and
# evaluated beside the rest as AGENT+NAME (on the eval cycles and the held-out trips); [] = expert=dp only.
# sdp: the causal expert (issue 26 item 3, docs/train.md), the SDP of the training split's driver model
experts: [sdp]
launcher: joblib  # hydra/launcher of every multirun (joblib: one job per core)
jobs_parallel: 2  # how many jobs of a multirun run at once (for the estimate only)
# overrides appended to every call of one stage (quick: coarse DP grids)
stage_overrides:
  dp: []
  train: []
  eval: []
# training budgets: our defaults (experiment=demo) and the seed's (experiment=paper, 1000 episodes:
# cut to fit 100 minutes on 2 cores, see `cut`)
budgets:
  demo:
    overrides: [experiment=demo]
    episodes: 48
    seeds: [0, 1, 2]
  paper:
    overrides: [experiment=paper, train.episodes=100]
    episodes: 100
    seeds: [0, 1, 2]
    cut: "experiment=paper trains 100 of the seed's 1000 episodes, 3 seeds: 1000 episodes of the three
      agents take ~1.8 h of one core per seed (est. 3.0 + 2.6 + 1.0 s an episode), 3 seeds ~2.8 h on
      2 cores; 100 episodes keep the spread over 3 seeds, and the peer table, within the 100 minutes"
ablations:
  enabled: true
  agent: ddpg_expert
  budget: demo
  seeds: [0]  # cut: 1 seed (the full pieces-on agent has 3, train_demo)
  variants: [no_eps, no_noise, no_preload, no_bc]  # conf/ablation/NAME.yaml
sensitivity:
  enabled: true
  agents: [ddpg_expert]
  budget: demo
  seeds: [0]  # cut: 1 seed, ddpg_expert only
  variants: [voc150, soc_ref07, mass_p10, mass_m10]  # conf/sensitivity/NAME.yaml
  eval_cycle: cycle2
multi_trip:
  enabled: true
  experiment: multitrip  # conf/experiment/multitrip.yaml: train.cycles = the split's training trips
  split: leave_vehicles_out  # conf/split/NAME.yaml: lists train and held_out (other households)
  episodes: 112  # the experiment's budget (for the estimate): 4 passes over 28 trips
  agents: [ddpg_expert]
  seeds: [0, 1]  # cut: 2 seeds (the DP and correction curves of the 28 trips: ~10 CPU-min, once, cached)
  overrides: []
  max_heldout: 0  # evaluate at most this many held-out trips (0: all)
  max_train_trips: 0  # train on the first N training trips only (0: all)
# issue 26 item 4 (docs/sdp.md, "Human-like"): `hev experiment humanlike`, the SDP (and `agent`, when
# set) from each held-out household's own earlier trips against the same from other households' trips,
# judged on its later trips. Runs after multi_trip, whose 28 training trips' DP experts it reuses (cache)
humanlike:
  enabled: true
  agent: ddpg_expert  # "": the SDP half only
  agent_episodes: 16
  overrides: []  # HumanlikeConfig keys, e.g. [others=train]
peers:
  enabled: true
  quick: false
  episodes: 20  # per run (hev bench peers --episodes): cut from the bench's 30, see `cut`
  jobs: 2  # runs at a time, one core each (hev bench peers --jobs)
  seeds: ""  # "0,1,2": the seed-settings table over seeds instead of `hev bench peers`
  cut: "hev bench peers runs 20 episodes per run (the bench's default: 30), seed 0: its 11 runs (3 of
    ours, SB3 DDPG/TD3/SAC/DQN under the seed's settings and under SB3's defaults) at ~100 env
    steps/s for SB3's continuous agents take ~50 min of one core at 30 episodes"
# docs/results.md is written from the run when true
write_docs: true
# seconds, for the plan's estimate before it starts: measured on the 2-core development machine at
# load 4-8 (BENCHMARKS.md, "hev bench train"; a 6-episode experiment=paper sweep, 3 jobs on 2 cores)
cost:
  process_s: 25  # start-up of one `hev` process and of each multirun job: imports, data, DP expert, plots
  episode_s:
    demo: {ddpg_expert: 3.3, ddpg: 3.0, dql: 2.1}
    # experiment=paper: one env, ~450 updates an episode (measured) at hev bench train's updates/s
    paper: {ddpg_expert: 3.0, ddpg: 2.6, dql: 1.0}
    multitrip: {ddpg_expert: 1.5, ddpg: 1.4, dql: 1.0}  # a trip: 827 s on average, cycle1 1813 s
  expert_s: 1  # ddpg_expert's implied equivalence actions of its DP expert on cycle1 (1813 steps: 0.4 s)
  trip_steps_mean: 827  # steps of a training trip of conf/split/leave_vehicles_out.yaml, on average
  trip_cache_s: 21  # DP and SoC-correction curve of one training trip, once (28 trips: ~10 CPU-min)
  dp_s: 40  # one cycle's DP at the stage's grid
  eval_cycle_s: 60  # one eval job: DP, its fuel-final-SoC curve, the baselines
  eval_policy_s: 3  # one policy driven over one cycle
  humanlike_sdp_s: 360  # the SDP half: 10 driver models and solves, 19 trips judged (cold caches)
  humanlike_agent_s: 900  # the agent half: 6 `hev train` runs (DP experts of 17 own trips), 19 trips
  peers_s: 2400  # the 11 runs of 30 episodes, one at a time
  peers_quick_s: 300
