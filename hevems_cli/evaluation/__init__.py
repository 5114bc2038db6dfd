"""Evaluation (`hev eval`): policies from the store, scoring with SoC correction, figures, report.

- `sources`: which trained policies to evaluate (run ids, policy paths, latest train run per agent).
- `baselines`: the registry of methods run beside the policies (DP, the rule), and their rollout.
- `scoring`: per-method figures (fuel, L/100 km, MPG, both SoC corrections of
  `hevems_cli.dp.soc_correction`, % of DP, decision time).
- `figures`: the seed's Fig. 5, 7/9, 8 and 10 as PNG.
- `report`: the Table 3-shaped comparison and report.md.
"""
