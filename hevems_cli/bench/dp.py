"""`hev bench dp`: the DP kernel on UDDS at the default grid, numba against the numpy reference.

1. UDDS (1369 steps x 701 SoC points x 115 engine powers), hard charge-sustaining band:
   `kernel_s` = backward recursion + forward pass (the forward pass is the same numba code for
   both, the reference being a reference for the recursion), JIT excluded (a one-step warm-up
   compiles or loads the cache first). numba: best of 7 (3 with --quick); numpy: one run per
   repeat (--quick: the first 400 steps, scaled counts shown). The ratio is numpy / numba, one per
   repeat (`--repeats`, default 3: a numpy run and a numba run back to back), shown as median
   [min, max].
2. Scaling: N (steps, a prefix of UDDS), S (SoC points) and A (actions) varied one at a time
   around the default; seconds, nominal evaluations N*S*A per second, nanoseconds per nominal
   evaluation, and a least-squares fit kernel_s = a N + b N S A (a fixed cost per step, thread
   wake-up and the boundary knots, plus a cost per evaluation) with its largest residual.
3. (not with --quick) start-up: the whole `hev dp cycle=udds` command in a fresh process, imports,
   Hydra, MLflow (a fresh temporary store) and plots included, DP cache off and on (a hit), and on
   with tracking off; beside `python -c pass` and `python -c "import hevems_cli.cli"` of the same run.
   Then `hev dp cycle=udds` exactly as typed in a new empty folder, 5 repeats each: tracking on (the
   default, tracking.mode=background), off, and on in sync mode: median and range, each against
   `python -c pass` taking its turn in the same repeats (the ratio of medians), the DP kernel
   time of this run beside them, and the 1.5 s target.

Targets (issue 4), after JIT warm-up on the 2-core machine: kernel <= 0.15 s and >= 8x numpy;
the whole command under 10 s; issue 12: `hev dp cycle=udds` <= 1.5 s end to end.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numba
import numpy as np

from hevems_cli import tracking
from hevems_cli.bench.harness import (
    DEFAULT_REPEATS,
    machine,
    python,
    save_figures,
    spread,
    spread_text,
    version,
)
from hevems_cli.configs.common import ProblemConfig, VehicleConfig
from hevems_cli.configs.dp import DPGridConfig
from hevems_cli.cycles import Cycle
from hevems_cli.dp.problem import make_terminal
from hevems_cli.dp.solver import Solver
from hevems_cli.model.api import prepare_steps
from hevems_cli.model.build import build_powertrain

DEFAULT = DPGridConfig(progress=False, cache=False)


def _machine() -> str:
    return machine(f"numba {numba.__version__} ({numba.get_num_threads()} threads, {numba.threading_layer()} layer)",
                   version(np), python())


def _head(steps, n):
    if n >= steps.n:
        return steps
    sl = slice(0, n)
    cut = {f: getattr(steps, f)[sl] for f in ("time_s", "dt_s", "v0_mps", "v1_mps", "vbar_mps", "accel_mps2",
                                               "force_n", "p_demand_w", "p_demand_requested_w")}
    return replace(steps, **cut, distance_m=float(np.sum(cut["vbar_mps"] * cut["dt_s"])))


def _kernel_time(solver: Solver, repeats: int) -> tuple[float, float, dict]:
    """(best, median) seconds of backward + forward, and the last solution's figures."""
    term = make_terminal(solver.dp_cfg, solver.problem)
    solver.warm_up()
    times, res = [], None
    for _ in range(repeats):
        res = solver.solve(term)
        times.append(res.kernel_s)
    return min(times), statistics.median(times), {"fuel_g": res.figures["fuel_g"], "cost_total": res.cost_total,
                                                  "backward_s": res.backward_s, "forward_s": res.forward_s}


def _wall(cmd: list[str], cwd: str, env: dict) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[:3])} failed: {r.stderr.strip()[-500:]}")
    return wall


def _startup() -> dict:
    """Whole-process seconds of `hev dp cycle=udds` (numba's on-disk cache warm, an existing store)
    with the DP cache off, with it on (a hit: no kernel), with it on and tracking off, and on a
    new store (its tables created), against
    `python -c pass` and `python -c 'import hevems_cli.cli'` measured in the same run."""
    hev = str(Path(sys.executable).with_name("hev"))
    py = sys.executable
    with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as tmp:
        def env(i: int) -> dict:  # store i: 0 the steady-state one, a new number a fresh store
            return dict(os.environ, MLFLOW_TRACKING_URI=f"sqlite:///{tmp}/mlflow{i}.db", HEV_NO_PROGRESS="1")

        dp = [hev, "dp", "cycle=udds", "dp.progress=false", f"dp.cache_dir={tmp}/cache"]
        # numba's cache, the DP cache and the store (env 0, the steady state) filled
        _wall([*dp, f"hydra.run.dir={tmp}/warm"], tmp, env(0))
        out = {
            "python_pass_s": min(_wall([py, "-c", "pass"], tmp, env(1)) for _ in range(3)),
            "import_cli_s": _wall([py, "-c", "import hevems_cli.cli"], tmp, env(1)),
            "hev_dp_udds_uncached_s": _wall([*dp, "dp.cache=false", f"hydra.run.dir={tmp}/a"], tmp, env(0)),
            "hev_dp_udds_cached_s": _wall([*dp, f"hydra.run.dir={tmp}/b"], tmp, env(0)),
            "hev_dp_udds_cached_untracked_s": _wall([*dp, "tracking.enabled=false", f"hydra.run.dir={tmp}/c"],
                                                    tmp, env(0)),
            # the first run on a new mlflow.db also creates its tables (MLflow's migrations)
            "hev_dp_udds_cached_fresh_store_s": _wall([*dp, f"hydra.run.dir={tmp}/d"], tmp, env(5)),
        }
        # the background recorders still draw and log into these folders: the folder is removed
        # only after them (on an idle machine the last ones outlive the measurements)
        for run in ("warm", "a", "b", "d"):
            if Path(tmp, run, tracking.JOURNAL).exists():
                tracking.wait_recorded(Path(tmp, run), timeout_s=120, poll_s=0.02)
    out["ratio_to_python_pass"] = out["hev_dp_udds_cached_s"] / out["python_pass_s"]
    return out


def _print_startup(st: dict) -> None:
    print("\nstart-up: whole process, seconds (numba cache warm, an existing MLflow store unless 'fresh')")
    for key in ("python_pass_s", "import_cli_s", "hev_dp_udds_uncached_s", "hev_dp_udds_cached_s",
                "hev_dp_udds_cached_untracked_s", "hev_dp_udds_cached_fresh_store_s"):
        print(f"  {key:<32} {st[key]:>7.2f}   x python -c pass {st[key] / st['python_pass_s']:>7.1f}")
    print(f"  target hev dp cycle=udds <= 1.5 s: {st['hev_dp_udds_cached_s'] <= 1.5} "
          f"({st['hev_dp_udds_cached_s']:.2f} s cached, {st['hev_dp_udds_uncached_s']:.2f} s uncached)")


STARTUP_REPEATS = 5
STARTUP_TARGET_S = 1.5  # issue 12
STARTUP_MODES = {"tracked": [], "untracked": ["tracking.enabled=false"], "tracked_sync": ["tracking.mode=sync"],
                 "tracked_no_plots": ["dp.plots=false"]}


def _startup_repeats(repeats: int = STARTUP_REPEATS) -> dict:
    """`hev dp cycle=udds` exactly as typed, each run in a new empty folder (its own ./mlflow.db and
    DP cache: the kernel runs), numba's cache warm: median and range of the process's wall seconds,
    tracked (the default, tracking.mode=background), untracked, tracked in sync mode, and tracked
    without the figures (what matplotlib costs). The modes take turns within each repeat, so that a
    change of load touches all of them. After a background run the bench waits, uncounted, until
    its recorder has logged the run (so that it does not load the next one) and reports that delay."""
    hev = str(Path(sys.executable).with_name("hev"))
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_TRACKING_URI"}
    env["HEV_NO_PROGRESS"] = "1"
    walls: dict[str, list[float]] = {mode: [] for mode in STARTUP_MODES}
    recorded: dict[str, list[float]] = {mode: [] for mode in STARTUP_MODES}
    baseline: list[float] = []  # `python -c pass`, taking its turn with the modes: the ratio's base
    with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as tmp:
        warm = Path(tmp, "warm")
        warm.mkdir()
        _wall([hev, "dp", "cycle=udds", "tracking.enabled=false"], str(warm), env)  # numba's cache filled
        for i in range(repeats):
            baseline.append(_wall([sys.executable, "-c", "pass"], str(warm), env))
            for mode, extra in STARTUP_MODES.items():
                folder = Path(tmp, f"{mode}{i}")
                folder.mkdir()
                walls[mode].append(_wall([hev, "dp", "cycle=udds", *extra], str(folder), env))
                t0 = time.perf_counter()
                if _wait_recorded(folder):
                    recorded[mode].append(time.perf_counter() - t0)
    base = statistics.median(baseline)
    out: dict = {"repeats": repeats, "target_s": STARTUP_TARGET_S,
                 "python_pass": {"median_s": base, "min_s": min(baseline), "max_s": max(baseline), "runs_s": baseline}}
    for mode, w in walls.items():
        out[mode] = {"median_s": statistics.median(w), "min_s": min(w), "max_s": max(w), "runs_s": w,
                     "x_python_pass": statistics.median(w) / base,
                     "recorded_after_s": statistics.median(recorded[mode]) if recorded[mode] else None}
    return out


def _wait_recorded(folder: Path) -> bool:
    """Wait for the recorder of the one run under `folder`; False when it was not tracked in the
    background."""
    journals = list(folder.glob("outputs/dp/*/" + tracking.JOURNAL))
    for journal in journals:
        tracking.wait_recorded(journal.parent, timeout_s=120, poll_s=0.02)
    return bool(journals)


def _print_startup_repeats(st: dict, kernel_s: float) -> None:
    print(f"\nstart-up: `hev dp cycle=udds` in a new empty folder, whole process, {st['repeats']} repeats "
          "(numba cache warm)")
    print(f"  {'tracking':<34} {'median_s':>9} {'min_s':>7} {'max_s':>7} {'x python -c pass':>17} {'recorded +s':>12}")
    b = st["python_pass"]
    print(f"  {'(baseline: python -c pass)':<34} {b['median_s']:>9.2f} {b['min_s']:>7.2f} {b['max_s']:>7.2f} "
          f"{1.0:>17.1f}")
    labels = {"tracked": "on (default: mode=background)", "untracked": "off (tracking.enabled=false)",
              "tracked_sync": "on, tracking.mode=sync", "tracked_no_plots": "on, dp.plots=false (no matplotlib)"}
    for mode, label in labels.items():
        r = st[mode]
        rec = "" if r["recorded_after_s"] is None else f"{r['recorded_after_s']:.2f}"
        print(f"  {label:<34} {r['median_s']:>9.2f} {r['min_s']:>7.2f} {r['max_s']:>7.2f} "
              f"{r['x_python_pass']:>17.1f} {rec:>12}")
    print(f"  DP kernel of the same run (best): {kernel_s:.3f} s")
    t = st["tracked"]
    ok = t["median_s"] <= st["target_s"]
    print(f"  target hev dp cycle=udds <= {st['target_s']} s (tracked, median): {ok} "
          f"({t['median_s']:.2f} s [{t['min_s']:.2f}, {t['max_s']:.2f}], {t['x_python_pass']:.1f}x python -c pass)")


def _scaling(pt, udds, problem, repeats: int, quick: bool):
    """The kernel time as one factor of N * S * A varies from the default; a linear fit of it."""
    variants = [("N", 342, 0.001, 500.0), ("N", 684, 0.001, 500.0), ("N", 1369, 0.001, 500.0),
                ("S", 1369, 0.004, 500.0), ("S", 1369, 0.002, 500.0), ("S", 1369, 0.0005, 500.0),
                ("A", 1369, 0.001, 2000.0), ("A", 1369, 0.001, 1000.0), ("A", 1369, 0.001, 250.0)]
    if quick:
        variants = [v for v in variants if v[2] >= 0.001 and v[3] >= 500.0]
    rows = []
    print(f"\nscaling (numba, best of {repeats}; one factor varied from the default)")
    print(f"{'vary':<5} {'N':>5} {'S':>5} {'A':>4} {'N*S*A':>12} {'kernel_s':>9} {'eval/s':>12} {'ns/eval':>8} "
          f"{'feasible':>9}")
    for vary, steps_n, soc_step, pe_step in variants:
        cfg = replace(DEFAULT, soc_step=soc_step, pe_step_w=pe_step)
        sol = Solver(pt, _head(udds, steps_n), problem, cfg)
        best, _, _ = _kernel_time(sol, repeats)
        evals = sol.tables.n * sol.grid.s * sol.grid.a
        feasible = sol.tables.evaluations * sol.grid.s / evals
        rows.append({"vary": vary, "steps": sol.tables.n, "soc_points": sol.grid.s, "action_points": sol.grid.a,
                     "evaluations": evals, "kernel_s": best, "evaluations_per_s": evals / best,
                     "ns_per_evaluation": best / evals * 1e9, "feasible_fraction": feasible})
        r = rows[-1]
        print(f"{vary:<5} {r['steps']:>5} {r['soc_points']:>5} {r['action_points']:>4} {evals:>12,} {best:>9.4f} "
              f"{r['evaluations_per_s']:>12.3e} {r['ns_per_evaluation']:>8.3f} {feasible:>9.2f}")
    ns = [r["ns_per_evaluation"] for r in rows]
    print(f"ns per nominal evaluation: {min(ns):.3f}-{max(ns):.3f} (max/min {max(ns) / min(ns):.2f})")
    # kernel_s = a * N + b * N*S*A: a fixed cost per step (thread wake-up, knots) plus the sweep
    x = np.array([[r["steps"], r["evaluations"]] for r in rows], dtype=float)
    y = np.array([r["kernel_s"] for r in rows])
    (a_step, b_eval), *_ = np.linalg.lstsq(x, y, rcond=None)
    resid = float(np.max(np.abs(x @ np.array([a_step, b_eval]) - y) / y))
    print(f"fit kernel_s = {a_step * 1e6:.1f} us * N + {b_eval * 1e9:.3f} ns * N*S*A "
          f"(largest relative residual {resid:.0%})")

    return rows, a_step, b_eval, resid


def _speedups(numpy_solver: Solver, numba_solver: Solver, rounds: int) -> tuple[list[float], float, dict]:
    """numpy / numba kernel seconds, one ratio per round (the two runs back to back, under the same
    load); also numpy's best seconds and its last figures."""
    ratios, best_np, fig_np = [], float("inf"), {}
    for _ in range(rounds):
        t_np, _, fig_np = _kernel_time(numpy_solver, 1)
        t_nb, _, _ = _kernel_time(numba_solver, 1)
        ratios.append(t_np / t_nb)
        best_np = min(best_np, t_np)
    return ratios, best_np, fig_np


def main(json_path: str | None = None, quick: bool = False, repeats: int | None = None) -> dict:
    rounds = repeats or DEFAULT_REPEATS
    repeats = 3 if quick else 7
    pt = build_powertrain(VehicleConfig())
    udds = prepare_steps(pt, Cycle.standard("udds"))
    problem = ProblemConfig()
    load0 = os.getloadavg()
    command = ("hev bench dp" + (" --quick" if quick else "") + f" --repeats {rounds}"
               + (f" --json {json_path}" if json_path else ""))
    print(f"machine: {_machine()}")
    print(f"command: {command}   load average before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}")

    # ---------------------------------------------------------------- numba vs numpy, default grid
    nb = Solver(pt, udds, problem, DEFAULT)
    best_nb, med_nb, fig_nb = _kernel_time(nb, repeats)
    ref_steps = _head(udds, 400) if quick else udds
    npy = Solver(pt, ref_steps, problem, replace(DEFAULT, kernel="numpy"))
    # with --quick the numpy run covers a prefix: compare with numba on the same prefix
    ratios, best_np, fig_np = _speedups(npy, Solver(pt, ref_steps, problem, DEFAULT) if quick else nb, rounds)
    speedup = spread(ratios)["median"]
    n, s, a = nb.tables.n, nb.grid.s, nb.grid.a
    print(f"\nUDDS, default grid: {n} steps x {s} SoC x {a} actions = {n * s * a:,} evaluations "
          f"({nb.tables.evaluations * s:,} statically feasible), hard band |SoC_N - 0.6| <= 0.005")
    print(f"{'kernel':<8} {'steps':>6} {'kernel_s':>9} {'median_s':>9} {'backward_s':>11} {'forward_s':>10} "
          f"{'fuel_g':>8}  x numpy (median [min, max] of {rounds})")
    print(f"{'numba':<8} {n:>6} {best_nb:>9.4f} {med_nb:>9.4f} {fig_nb['backward_s']:>11.4f} "
          f"{fig_nb['forward_s']:>10.4f} {fig_nb['fuel_g']:>8.2f}  {spread_text(ratios, '.1f')}")
    print(f"{'numpy':<8} {ref_steps.n:>6} {best_np:>9.4f} {best_np:>9.4f} {fig_np['backward_s']:>11.4f} "
          f"{fig_np['forward_s']:>10.4f} {fig_np['fuel_g']:>8.2f}  1.0")

    rows, a_step, b_eval, resid = _scaling(pt, udds, problem, repeats, quick)
    startup = None if quick else _startup()
    startup_repeats = None if quick else _startup_repeats()
    whole = None if startup is None else startup["hev_dp_udds_uncached_s"]
    load1 = os.getloadavg()
    print("")
    if startup is not None:
        _print_startup(startup)
        _print_startup_repeats(startup_repeats, best_nb)
    print(f"targets: kernel <= 0.15 s: {best_nb <= 0.15} ({best_nb:.3f} s); >= 8x numpy: {min(ratios) >= 8.0} "
          f"(worst repeat {min(ratios):.1f}x)" + ("" if whole is None else f"; whole command < 10 s: {whole < 10.0} ({whole:.1f} s)"))
    print(f"load average after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")

    figures = {
        "machine": _machine(), "command": command, "quick": quick, "load_average_before": load0,
        "load_average_after": load1, "steps": n, "soc_points": s, "action_points": a, "evaluations": n * s * a,
        "kernel_s_numba": best_nb, "kernel_s_numba_median": med_nb, "kernel_s_numpy": best_np,
        "numpy_steps": ref_steps.n, "speedup": speedup, "speedup_spread": spread(ratios), "fuel_g_numba": fig_nb["fuel_g"],
        "fuel_g_numpy": fig_np["fuel_g"], "scaling": rows, "hev_dp_udds_wall_s": whole, "startup": startup,
        "startup_repeats": startup_repeats,
        "fit_s_per_step": float(a_step), "fit_s_per_evaluation": float(b_eval), "fit_max_rel_residual": resid,
    }
    save_figures(json_path, figures)
    return figures


if __name__ == "__main__":  # pragma: no cover
    main(*sys.argv[1:2])
