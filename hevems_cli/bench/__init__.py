"""`hev bench NAME`: benchmarks that print the machine, the command, their figures and a ratio
against a baseline measured in the same run."""

import os
import platform


def cpu_name() -> str:
    """The processor's model name (from /proc/cpuinfo where there is one) and its CPU count."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} CPUs"
