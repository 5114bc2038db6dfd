# experiment=paper, DDPG-only keys (the actor; the seed's learning rate, 0.001, is the default). The
# seed's actions, engine power in [0, 57] kW, with the default engine-off band of the actor's range
# (requests in [-6, 0] kW are all "engine off", so the executed powers are the seed's): the seed's
# linear map puts "off" at the single point u = -1, and the actor then ran the engine at ~5 kW in
# almost every step (docs/train.md, "The seed's
# settings": 27.5 % -> 14.4 % from DP, ddpg, cycle1, 16 episodes, median of 3 seeds).
# the powers below 5 kW on a sliver of the actor's range: every power of [0, 57] kW can still be
# asked for, but the actor's smooth output rarely lands where the BSFC is poor and DP never runs
# (docs/train.md, "The seed's settings", "The low-power sliver": 18.4 -> 9.1 % from DP, ddpg,
# UDDS, 30 episodes, median of 3 seeds)
p_on_min_w: 5000.0
low_power_share: 0.002
# the actor's action search (docs/train.md, "The seed's settings"): not a seed setting, our remedy
# for the actor stuck between engine off and the efficient powers under the seed's action range
action_search: 16
