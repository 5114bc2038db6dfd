"""`hev bench sdp`: one value-iteration sweep of the shortest-path SDP, numba against the numpy
reference of the same sweep, and the whole `hev sdp` on the training split.

1. The driver chain of the training split (conf/split/leave_vehicles_out.yaml's `train`) at the
   default grids (`sdp.soc_step=0.005 sdp.pe_step_w=1000`): one Bellman sweep J -> J' with
   `sdp.solver._Sweeper`, the object `hev sdp` sweeps with, on a J `WARM_SWEEPS` sweeps from the
   key-off cost (so that the expectation and the interpolation see a cost-to-go of the usual
   shape). JIT excluded (a first sweep compiles or loads numba's cache). Per repeat (`--repeats`,
   default 3): `NUMBA_SWEEPS` numba sweeps and `NUMPY_SWEEPS` numpy sweeps back to back, the
   median of each, and their ratio numpy / numba (one per repeat, so both sides share the load);
   shown as median [min, max] over the repeats. Same values: max |J'| difference (and EJ's) and
   the share of (state, SoC) where both pick the same engine power.
2. `hev sdp` in a fresh process on the training split, cold: a new `sdp.cache_dir` (so the chain
   is estimated and the value iteration runs) and a new MLflow store, tracking as by default, the
   comparison with DP on `cycle` included; twice, sharing a new NUMBA_CACHE_DIR: first numba's
   cache cold (every jitted function compiled, as on a first run after install), then warm (as the
   first run left it). Wall seconds of each against the 60 s target (issue 26), with the value
   iteration's sweeps, residual max |J' - J| and bound on |J - J*| from its summary.json.

--quick (for the tests): three trips at `sdp.soc_step=0.01 sdp.pe_step_w=2000`, fewer sweeps,
and one `hev sdp` (numba's default cache) on the same three trips and grids with `sdp.tol_g=0.5`
(the target not judged).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numba
import numpy as np

from hevems_cli.bench.harness import (
    DEFAULT_REPEATS,
    cell,
    machine,
    python,
    save_figures,
    spread,
    spread_cell,
    version,
)

TARGET_S = 60.0  # issue 26: `hev sdp` on the training split within 60 s on 2 cores
WARM_SWEEPS = 20  # sweeps from the key-off cost to the J the sweeps are timed on
NUMBA_SWEEPS, NUMPY_SWEEPS = 20, 3  # per repeat (--quick: 10, 2)
QUICK_TRIPS = ("cmap_4112082_1_20070703T072005", "cmap_4112082_1_20070703T134035", "cmap_4112082_1_20070703T163548")
QUICK_GRID = {"soc_step": 0.01, "pe_step_w": 2000.0}
QUICK_TOL_G = 0.5


@dataclass(frozen=True)
class Setup:
    """What the bench runs: the chain's trips, the SDP grid overrides, the sweeps and `hev sdp`'s overrides."""

    label: str
    trips: tuple[str, ...] | None  # None: the training split
    grid: dict
    numba_sweeps: int
    numpy_sweeps: int
    hev_args: tuple[str, ...]


def setup(quick: bool) -> Setup:
    if not quick:
        return Setup("training split (conf/split/leave_vehicles_out.yaml: train)", None, {}, NUMBA_SWEEPS,
                     NUMPY_SWEEPS, ())
    args = (f"driver.trips=[{','.join(QUICK_TRIPS)}]", *(f"sdp.{k}={v}" for k, v in QUICK_GRID.items()),
            f"sdp.tol_g={QUICK_TOL_G}")
    return Setup("--quick: sdp.soc_step=0.01 sdp.pe_step_w=2000", QUICK_TRIPS,
                 QUICK_GRID, 10, 2, args)


def _machine() -> str:
    return machine(f"numba {numba.__version__} ({numba.get_num_threads()} threads, {numba.threading_layer()} layer)",
                   version(np), python(), load=True)


# ---------------------------------------------------------------- the pure parts: ratios and table


def sweep_figures(numba_s: list[list[float]], numpy_s: list[list[float]]) -> dict:
    """Per repeat i, `numba_s[i]` / `numpy_s[i]` are the seconds of each sweep of that repeat: the
    median sweep of each kernel per repeat, the ratio numpy / numba per repeat, and the spreads of
    the three over the repeats."""
    if len(numba_s) != len(numpy_s) or not numba_s:
        raise ValueError("sweep_figures: one list of sweeps per repeat for each kernel")
    nb = [float(np.median(r)) for r in numba_s]
    npy = [float(np.median(r)) for r in numpy_s]
    ratios = [b / a for a, b in zip(nb, npy, strict=True)]
    return {"numba_s": nb, "numpy_s": npy, "ratios": ratios, "numba": spread(nb), "numpy": spread(npy),
            "ratio": spread(ratios)}


def sweep_table(fig: dict, size: dict, same: dict) -> list[str]:
    """The sweep's lines: the chain's size, a row per kernel (ms per sweep, x numpy), the values' agreement."""
    n = fig["numba"]["n"]
    head = (f"{'kernel':<7} {'sweeps/repeat':>13}  {'ms per sweep (median [min, max] of ' + str(n) + ')':<42} "
            f"x numpy (median [min, max])")
    ms = {k: {**fig[k], **{q: fig[k][q] * 1e3 for q in ("median", "min", "max")}} for k in ("numba", "numpy")}
    return [
        f"{size['states']} driving states x {size['soc_points']} SoC x {size['action_points']} engine powers, "
        f"{size['feasible']:,} feasible (state, SoC, action) evaluations per sweep",
        head,
        f"{'numba':<7} {size['numba_sweeps']:>13}  {spread_cell(ms['numba'], '.2f'):<42} {spread_cell(fig['ratio'], '.1f')}",
        f"{'numpy':<7} {size['numpy_sweeps']:>13}  {spread_cell(ms['numpy'], '.2f'):<42} 1.0",
        f"same values: max |J'_numba - J'_numpy| = {same['max_abs_diff_J_g']:.3g} g, max |EJ| difference "
        f"{same['max_abs_diff_EJ_g']:.3g} g, same engine power at {same['policy_agree']:.2%} of (state, SoC), "
        f"{same['finite_J']:.2%} of J' finite",
    ]


def end_to_end_lines(runs: list[dict], target_s: float | None) -> list[str]:
    """`hev sdp`'s lines: the command (the same for every run), then a row per run: numba's cache,
    wall seconds against the target, the value iteration's figures."""
    lines = [f"command: {runs[0]['command']}",
             f"{'numba cache':<12} {'wall_s':>7} {'target':>16} {'sweeps':>7} {'vi_s':>6} {'residual_g':>11} "
             f"{'bound_g':>8} {'converged':>9} {'stage_s':>7}"]
    for e2e in runs:
        verdict = "-" if target_s is None else f"{e2e['wall_s'] <= target_s} (<= {target_s:.0f} s)"
        lines.append(f"{e2e['numba_cache']:<12} {e2e['wall_s']:>7.1f} {verdict:>16} {cell(e2e['iterations']):>7} "
                     f"{cell(e2e['kernel_s'], 1):>6} {e2e['residual_g']:>11.2e} {cell(e2e['error_bound_g'], 3):>8} "
                     f"{cell(e2e['converged']):>9} {cell(e2e['stage_s'], 1):>7}")
    return lines


# ---------------------------------------------------------------- the measurements


def _chain(s: Setup):
    """(powertrain, driver model, the Sweeper of `hev sdp`'s defaults on it, J to sweep)."""
    from hevems_cli.configs.common import ProblemConfig, VehicleConfig
    from hevems_cli.configs.sdp import DriverConfig, SDPGridConfig
    from hevems_cli.cycles import resolve_cycle
    from hevems_cli.model.build import build_powertrain
    from hevems_cli.sdp import driver_model as dm
    from hevems_cli.sdp.cache import driver_grid, training_trips
    from hevems_cli.sdp.problem import build_state_tables, make_keyoff, sdp_grid
    from hevems_cli.sdp.solver import _Sweeper

    driver, sdp_cfg, problem = DriverConfig(), replace(SDPGridConfig(), **s.grid), ProblemConfig()
    pt = build_powertrain(VehicleConfig())
    trips = list(s.trips) if s.trips else training_trips(driver)
    model = dm.estimate([resolve_cycle(t, driver.catalog_dir) for t in trips], driver_grid(driver),
                        alpha=float(driver.alpha), pt=pt)
    keyoff = make_keyoff(sdp_cfg, problem)
    grid, tables, _ = build_state_tables(pt, model, sdp_grid(pt, sdp_cfg))

    def sweeper(kernel: str):
        return _Sweeper(pt, model, grid, tables, problem, keyoff, kernel, float(sdp_cfg.unservable_g))

    J = np.ascontiguousarray(np.broadcast_to(keyoff.cost(grid.soc), (model.n, grid.s)), dtype=float)
    numba_sweep = sweeper("numba")
    for _ in range(WARM_SWEEPS):  # the first compiles or loads numba's cache
        J, _ = numba_sweep(J)
    size = {"trips": len(trips), "states": model.n, "soc_points": grid.s, "action_points": grid.a,
            "feasible": int(np.diff(tables.act_ptr).sum()) * grid.s}
    return numba_sweep, sweeper("numpy"), J, size


def _timed_sweeps(sweep, J, n: int) -> list[float]:
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        sweep(J)
        out.append(time.perf_counter() - t0)
    return out


def _same(numba_sweep, numpy_sweep, J) -> dict:
    """The two kernels' J', EJ and policy on the same J."""
    Jb, _ = numba_sweep(J)
    EJb, polb = numba_sweep.EJ.copy(), numba_sweep.pol.copy()
    Jp, _ = numpy_sweep(J)
    fin = np.isfinite(Jb) & np.isfinite(Jp)
    both = np.isfinite(EJb) & np.isfinite(numpy_sweep.EJ)
    return {"max_abs_diff_J_g": float(np.max(np.abs(Jb - Jp)[fin])) if fin.any() else float("nan"),
            "inf_mismatch": int(np.sum(np.isfinite(Jb) != np.isfinite(Jp))),
            "max_abs_diff_EJ_g": float(np.max(np.abs(EJb - numpy_sweep.EJ)[both])) if both.any() else float("nan"),
            "policy_agree": float(np.mean(polb == numpy_sweep.pol)), "finite_J": float(np.mean(np.isfinite(Jb)))}


def _end_to_end(s: Setup, numba_dir: str | None, label: str) -> dict:
    """`hev sdp` as a user types it (plus its overrides), in a fresh process: new cache dir, new
    store; numba's cache in `numba_dir` (NUMBA_CACHE_DIR; None: numba's default, beside the sources)."""
    hev = str(Path(sys.executable).with_name("hev"))
    with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as tmp:
        run_dir = Path(tmp, "run")
        args = ["sdp", *s.hev_args, f"sdp.cache_dir={tmp}/cache", f"hydra.run.dir={run_dir}"]
        env = dict(os.environ, MLFLOW_TRACKING_URI=f"sqlite:///{tmp}/mlflow.db", HEV_NO_PROGRESS="1")
        if numba_dir is not None:
            env["NUMBA_CACHE_DIR"] = numba_dir
        t0 = time.perf_counter()
        r = subprocess.run([hev, *args], cwd=tmp, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            raise RuntimeError(f"hev sdp failed: {r.stderr.strip()[-800:]}")
        summ = json.loads((run_dir / "summary.json").read_text())
        _wait_recorded(run_dir)
    shown = ["hev", "sdp", *s.hev_args, "sdp.cache_dir=<new empty folder>"]
    return {"command": " ".join(shown), "numba_cache": label, "wall_s": wall, "stage_s": summ.get("wall_s"),
            **{k: summ.get(k) for k in ("trips", "iterations", "kernel_s", "residual_g", "error_bound_g",
                                        "converged", "tables_s", "cache_hit")}}


def _end_to_end_runs(s: Setup, quick: bool) -> list[dict]:
    if quick:
        return [_end_to_end(s, None, "default")]
    with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as numba_dir:
        return [_end_to_end(s, numba_dir, "cold"), _end_to_end(s, numba_dir, "warm")]


def _wait_recorded(run_dir: Path) -> None:
    """The background recorder draws and logs into `run_dir`: the folder is removed only after it."""
    from hevems_cli import tracking

    if Path(run_dir, tracking.JOURNAL).exists():
        tracking.wait_recorded(run_dir, timeout_s=120, poll_s=0.05)


def main(json_path: str | None = None, quick: bool = False, repeats: int | None = None) -> dict:
    rounds = repeats or DEFAULT_REPEATS
    s = setup(quick)
    load0 = os.getloadavg()
    command = ("hev bench sdp" + (" --quick" if quick else "") + f" --repeats {rounds}"
               + (f" --json {json_path}" if json_path else ""))
    print(f"machine: {_machine()}")
    print(f"command: {command}   load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")

    numba_sweep, numpy_sweep, J, size = _chain(s)
    size.update(numba_sweeps=s.numba_sweeps, numpy_sweeps=s.numpy_sweeps)
    numpy_sweep(J)  # numpy's first call (allocation, lazy imports) outside the timing
    nb, npy = [], []
    for _ in range(rounds):
        nb.append(_timed_sweeps(numba_sweep, J, s.numba_sweeps))
        npy.append(_timed_sweeps(numpy_sweep, J, s.numpy_sweeps))
    fig = sweep_figures(nb, npy)
    same = _same(numba_sweep, numpy_sweep, J)
    print(f"\none value-iteration sweep, {s.label}, {size['trips']} trips, on J {WARM_SWEEPS} sweeps from the "
          f"key-off cost (JIT excluded)")
    for line in sweep_table(fig, size, same):
        print(line)

    where = f"--quick: {len(QUICK_TRIPS)} trips" if quick else "training split"
    numba_runs = ("numba's default cache" if quick else "numba's cache first cold (a new NUMBA_CACHE_DIR, as on a "
                  "first run after install), then warm (the same folder, as the first run left it)")
    print(f"\n`hev sdp` end to end, {where}: one run each in a fresh process with a new sdp.cache_dir and MLflow "
          f"store (SDP cold); {numba_runs}")
    runs = _end_to_end_runs(s, quick)
    target = None if quick else TARGET_S
    for line in end_to_end_lines(runs, target):
        print(line)
    load1 = os.getloadavg()
    walls = ", ".join(f"{e['wall_s']:.1f} s numba cache {e['numba_cache']}" for e in runs)
    ok = "-" if target is None else " / ".join(str(e["wall_s"] <= target) for e in runs)
    print(f"\ntargets: hev sdp on the training split <= {TARGET_S:.0f} s: {ok} ({walls}); "
          f"numba = numpy: {same['max_abs_diff_J_g']:.3g} g max |J'| difference")
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")

    figures = {"machine": _machine(), "command": command, "quick": quick, "load_average_before": load0,
               "load_average_after": load1, **size, "sweep": fig, "same": same, "end_to_end": runs,
               "target_s": target}
    save_figures(json_path, figures)
    return figures


if __name__ == "__main__":  # pragma: no cover
    main(*sys.argv[1:2])
