"""What the `hev eval` probes share: extra methods in the registry, then `hev eval` per cycle."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from hevems_cli.evaluation import baselines


def cycle_args(cycle: str) -> list[str]:
    """`hev eval`'s overrides for a cycle: a trip id (cmap_...), a .csv file, or a cycle name."""
    if cycle.startswith("cmap"):
        return ["cycle=catalog", f"cycle.trip_id={cycle}"]
    if cycle.endswith(".csv"):
        return ["cycle=file", f"cycle.path={cycle}", f"cycle.name={Path(cycle).stem}"]
    return [f"cycle={cycle}"]


def register(name: str, factory, colour: str = "tab:green") -> None:
    """`factory(case) -> policy(k, soc) -> W` as the `hev eval` method NAME (this process only)."""
    baselines.BASELINES[name] = baselines.Baseline(name, colour, baselines.policy_baseline(factory))


def eval_cycles(cycles: list[str], out: Path, overrides: Sequence[str] = ()) -> None:
    """`hev eval` (tracking off, no figures, then `overrides`) on each cycle, into out/<cycle name>/."""
    from hevems_pipelines.runner import run_hydra

    for cyc in cycles:
        print("==", cyc, flush=True)
        try:
            run_hydra("eval", [*cycle_args(cyc), "tracking.enabled=false", f"hydra.run.dir={Path(out) / Path(cyc).stem}",
                               "eval.plots=false", *overrides])
        except SystemExit as e:  # the stage exits; go on with the next cycle
            print("exit", e)
