# @package _global_
# Multi-trip ("human-like") training, the seed's Sec. 3: DP-optimal controls of many historical
# real-world trips as expert knowledge. The training set is the `train` list of the leave-vehicles-out
# split, conf/split/leave_vehicles_out.yaml (its header gives the rule; tests/unit/test_split.py checks that
# the two lists are the same). Episode e runs trip e mod 28: 112 episodes = 4 passes over the 28 trips,
# 92616 env steps, about the env steps of `experiment=demo` on cycle1 (48 x 1813).
# hev train experiment=multitrip agent=ddpg_expert ; evaluate on the split's `held_out` trips.
# Cost: the first run solves DP and the SoC-correction curves of all 28 trips (measured: 17 min wall,
# 10 CPU-min, on the loaded 2-core machine, for 29 s of training at 16 episodes); they are cached
# under `dp.cache_dir` (.hev_cache/dp), so later runs and other agents reuse them.
train:
  episodes: 112
  eval_every: 56
  checkpoint_every: 56
  cycles:
    - cmap_4033363_3_20070820T065228
    - cmap_4033363_3_20070820T163939
    - cmap_4033363_3_20070821T054528
    - cmap_4105836_2_20070531T140117
    - cmap_4105836_2_20070531T143922
    - cmap_4105836_2_20070531T150736
    - cmap_4108468_1_20070622T170642
    - cmap_4108468_1_20070622T195214
    - cmap_4108468_1_20070623T115650
    - cmap_4108468_2_20070621T150001
    - cmap_4108468_2_20070621T181410
    - cmap_4108468_2_20070621T183301
    - cmap_4111928_1_20070519T044302
    - cmap_4111928_1_20070519T172326
    - cmap_4111928_1_20070521T102811
    - cmap_4112082_1_20070703T072005
    - cmap_4112082_1_20070703T134035
    - cmap_4112082_1_20070703T163548
    - cmap_4113492_1_20070517T080202
    - cmap_4113492_1_20070517T162007
    - cmap_4115766_1_20070328T101851
    - cmap_4115766_1_20070328T120520
    - cmap_4115766_2_20070328T073126
    - cmap_4115766_2_20070328T083509
    - cmap_4115766_2_20070328T121609
    - cmap_4115985_1_20070423T064751
    - cmap_4116880_1_20070423T104946
    - cmap_4116880_1_20070423T184639
