# experiment=paper, DDPG-only keys (the actor): engine power in [0, 57] kW, no engine-off band.
lr_actor: 0.001
action_low_w: 0.0
