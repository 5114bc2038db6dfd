# Expert actions: DP's optimal engine power on each training cycle (hevems_cli.dp.solve_cached, cached).
# source=dp is the ExpertConfig schema's default (hevems_cli.configs.train).
