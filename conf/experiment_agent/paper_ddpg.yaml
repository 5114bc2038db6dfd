# experiment=paper, DDPG-only keys (the actor): engine power in [0, 57] kW, no engine-off band.
lr_actor: 0.001
action_low_w: 0.0
# the actor's action search (docs/train.md, "The seed's settings"): not a seed setting, our remedy
# for the actor stuck between engine off and the efficient powers under the seed's action range
action_search: 16
