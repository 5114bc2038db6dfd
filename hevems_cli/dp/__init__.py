"""Dynamic programming on the SPEC §2 model: the global optimum and the expert trajectories.

- `solve(pt, steps, problem, dp_cfg) -> DPResult`
- `solve_cached(vehicle_cfg, cycle, problem, dp_cfg, cache_dir) -> DPResult`
- `fuel_vs_final_soc(pt, steps, problem, dp_cfg, soc_finals) -> DataFrame(soc_final, fuel_g, ...)`
- `soc_correction`: DP's reference on a cycle and the SoC correction against it (curve, slope,
  corrected fuel, gap / % of DP); `tradeoff_slope`, `fuel_at_final_soc` on a trade-off table.
See docs/dp.md.
"""

from hevems_cli.dp.cache import cache_key, solve_cached
from hevems_cli.dp.soc_correction import fuel_at_final_soc, tradeoff_slope
from hevems_cli.dp.solver import DPResult, Solver, fuel_vs_final_soc, solve

__all__ = ["DPResult", "Solver", "cache_key", "fuel_at_final_soc", "fuel_vs_final_soc", "solve", "solve_cached",
           "tradeoff_slope"]
