"""`hev bench NAME`: benchmarks that print the machine, the command, their figures and a ratio
against a baseline measured in the same run. What they share (the machine line, the spread over
repeats, the table cells, the short cycle) is `bench.harness`; the names below are re-exported for
the callers outside the benchmarks (`hev experiment reproduce`'s report, the tests)."""

from hevems_cli.bench.harness import DEFAULT_REPEATS, cpu_name, short_cycle_csv, spread, spread_text

__all__ = ["DEFAULT_REPEATS", "cpu_name", "short_cycle_csv", "spread", "spread_text"]
