"""What every `hev bench NAME` shares: the machine line, the repeats' spread, the timing and the
table cells. One copy here; the benchmark modules only say which libraries their line names.

The machine line is the processor (and, for the long benchmarks, the load average when the run
started), then the versions and thread counts the figures depend on, comma-separated:
`machine("torch 2.5 (1 thread)", python(), load=True)` ->
"Intel(R) Xeon(R) ..., 2 CPUs (load 1.3 at start), torch 2.5 (1 thread), Python 3.11.9".
"""

from __future__ import annotations

import math
import os
import platform
import statistics
import time
from pathlib import Path

DEFAULT_REPEATS = 3  # `--repeats`: how often a benchmark repeats what its ratios are made of


# ---------------------------------------------------------------- the machine


def cpu_name() -> str:
    """The processor's model name (from /proc/cpuinfo where there is one) and its CPU count."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} CPUs"


def load_now() -> float:
    """The 1-minute load average (nan where the platform has none)."""
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")


def python() -> str:
    """'Python 3.11.9'."""
    return f"Python {platform.python_version()}"


def version(module, label: str | None = None) -> str:
    """'<label> <module.__version__>' (label: the module's name)."""
    return f"{label or module.__name__} {module.__version__}"


def machine(*parts: str, load: bool = False) -> str:
    """The benchmark's machine line: `cpu_name()`, with '(load X at start)' when `load`, then `parts`."""
    head = cpu_name() + (f" (load {load_now():.1f} at start)" if load else "")
    return ", ".join([head, *parts])


# ---------------------------------------------------------------- worker processes


def exit_with_parent(poll_s: float = 1.0) -> None:
    """In a benchmark's worker process (a `ProcessPoolExecutor` initializer): exit as soon as the
    process that started it is gone. A killed or interrupted `hev bench` otherwise leaves its
    workers running their task to the end, orphaned, on the cores the next run measures on."""
    import threading

    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


# ---------------------------------------------------------------- repeats and cells


def spread(values) -> dict:
    """Median and range of a figure over the repeats of one run: what is signal and what is noise."""
    vals = sorted(float(v) for v in values)
    return {"median": statistics.median(vals), "min": vals[0], "max": vals[-1], "n": len(vals)}


def spread_cell(s: dict, fmt: str = ".2f") -> str:
    """'median [min, max]' of a `spread` (just the median when it is of one value)."""
    if s["n"] == 1:
        return f"{s['median']:{fmt}}"
    return f"{s['median']:{fmt}} [{s['min']:{fmt}}, {s['max']:{fmt}}]"


def spread_text(values, fmt: str = ".2f") -> str:
    """'median [min, max]' of `values` (just the value when there is one)."""
    return spread_cell(spread(values), fmt)


def _finite(values) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(v)]


def median_range(values, fmt: str) -> str:
    """'median [min, max]' of the values that are not None nor nan, always with the range ('-' when none)."""
    vals = _finite(values)
    if not vals:
        return "-"
    return f"{statistics.median(vals):{fmt}} [{min(vals):{fmt}}, {max(vals):{fmt}}]"


def median_or_none(values):
    """The median of the values that are not None (None when there is none)."""
    vals = [v for v in values if v is not None]
    return statistics.median(vals) if vals else None


def cell(x, nd: int = 1) -> str:
    """A table cell: a float to `nd` decimals, '-' for None or nan, anything else as str."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{nd}f}" if isinstance(x, float) else str(x)


# ---------------------------------------------------------------- timing and inputs


def save_figures(json_path: str | None, figures: dict) -> None:
    """`--json PATH`: the bench's figures written atomically, and the path said on stdout."""
    if json_path:
        from hevems_cli.io import write_json_atomic

        write_json_atomic(Path(json_path), figures)
        print(f"wrote {json_path}")


def timed(fn) -> float:
    """Wall seconds of one call of `fn()`."""
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def short_cycle_csv(where: Path) -> Path:
    """`where/short.csv`: the 209 s first hill of Japan 10-15, ending at a standstill (fast DP, fast
    episodes): the small cycle of the tiny sweeps here and of the tests (`cycle=file cycle.path=...`)."""
    import pandas as pd  # lazy: the machine line and the cells need no pandas

    from hevems_cli.cycles import Cycle

    path = Path(where) / "short.csv"
    if not path.exists():
        c = Cycle.standard("japan_10_15")
        pd.DataFrame({"time_s": c.time_s[:210], "speed_mps": c.speed_mps[:210]}).to_csv(path, index=False)
    return path
