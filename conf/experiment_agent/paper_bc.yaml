# experiment=paper, bc's actor: the seed's action range, engine power in [0, 57] kW (as paper_ddpg.yaml).
action_low_w: 0.0
