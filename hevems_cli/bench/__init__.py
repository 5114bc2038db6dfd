"""`hev bench NAME`: benchmarks that print the machine, the command, their figures and a ratio
against a baseline measured in the same run."""

import os
import platform
import statistics
from pathlib import Path

import pandas as pd

from hevems_cli.cycles import Cycle


def cpu_name() -> str:
    """The processor's model name (from /proc/cpuinfo where there is one) and its CPU count."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} CPUs"


def short_cycle_csv(where: Path) -> Path:
    """`where/short.csv`: the 209 s first hill of Japan 10-15, ending at a standstill (fast DP, fast
    episodes): the small cycle of the tiny sweeps here and of the tests (`cycle=file cycle.path=...`)."""
    path = Path(where) / "short.csv"
    if not path.exists():
        c = Cycle.standard("japan_10_15")
        pd.DataFrame({"time_s": c.time_s[:210], "speed_mps": c.speed_mps[:210]}).to_csv(path, index=False)
    return path


DEFAULT_REPEATS = 3  # `--repeats`: how often a benchmark repeats what its ratios are made of


def spread(values) -> dict:
    """Median and range of a figure over the repeats of one run: what is signal and what is noise."""
    vals = sorted(float(v) for v in values)
    return {"median": statistics.median(vals), "min": vals[0], "max": vals[-1], "n": len(vals)}


def spread_text(values, fmt: str = ".2f") -> str:
    """'median [min, max]' of `values` (just the value when there is one)."""
    s = spread(values)
    if s["n"] == 1:
        return f"{s['median']:{fmt}}"
    return f"{s['median']:{fmt}} [{s['min']:{fmt}}, {s['max']:{fmt}}]"
