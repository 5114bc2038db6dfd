"""Dynamic programming on the SPEC §2 model: the global optimum and the expert trajectories.

- `solve(pt, steps, problem, dp_cfg) -> DPResult`
- `solve_cached(vehicle_cfg, cycle, problem, dp_cfg, cache_dir) -> DPResult`
- `fuel_vs_final_soc(pt, steps, problem, dp_cfg, soc_finals) -> DataFrame(soc_final, fuel_g, ...)`
See docs/dp.md.
"""

from hevems_cli.dp.cache import cache_key, solve_cached
from hevems_cli.dp.solver import DPResult, Solver, fuel_at_final_soc, fuel_vs_final_soc, solve, tradeoff_slope

__all__ = ["DPResult", "Solver", "cache_key", "fuel_at_final_soc", "fuel_vs_final_soc", "solve", "solve_cached",
           "tradeoff_slope"]
