"""The one harness every `hev bench NAME` shares (hevems_cli/bench/harness.py): hand-made figures."""

import math
import types

from hevems_cli.bench import harness


def test_machine_line_is_the_cpu_then_the_parts_and_the_load_only_when_asked(monkeypatch):
    monkeypatch.setattr(harness, "cpu_name", lambda: "CPU X, 2 CPUs")
    monkeypatch.setattr(harness, "load_now", lambda: 1.26)
    fake = types.SimpleNamespace(__name__="numpy", __version__="9.9")
    assert harness.machine(harness.version(fake), "torch threads 1") == "CPU X, 2 CPUs, numpy 9.9, torch threads 1"
    assert harness.machine(harness.version(fake, "np"), load=True) == "CPU X, 2 CPUs (load 1.3 at start), np 9.9"
    assert harness.python().startswith("Python 3.")


def test_spread_and_its_text_over_repeats():
    assert harness.spread([3, 1, 2]) == {"median": 2.0, "min": 1.0, "max": 3.0, "n": 3}
    assert harness.spread_text([3, 1, 2], ".1f") == "2.0 [1.0, 3.0]"
    assert harness.spread_text([4.25]) == "4.25"  # one repeat: no range
    assert harness.spread_cell({"median": 5.0, "min": 4.0, "max": 6.0, "n": 2}, ".0f") == "5 [4, 6]"


def test_median_range_skips_missing_values_and_always_shows_the_range():
    assert harness.median_range([1, None, 2.5, math.nan, 3], ".1f") == "2.5 [1.0, 3.0]"
    assert harness.median_range([2], ".0f") == "2 [2, 2]"
    assert harness.median_range([None, math.nan], ".1f") == "-"
    assert harness.median_or_none([None, 1, 3, 2]) == 2
    assert harness.median_or_none([None]) is None


def test_cells_floats_to_decimals_and_missing_to_a_dash():
    assert [harness.cell(x) for x in (None, math.nan, 1.25, 3, "a")] == ["-", "-", "1.2", "3", "a"]
    assert harness.cell(1.234, 2) == "1.23"


def test_short_cycle_is_209_s_from_standstill_to_standstill(tmp_path):
    import pandas as pd

    df = pd.read_csv(harness.short_cycle_csv(tmp_path))
    assert len(df) == 210 and df["time_s"].iloc[-1] - df["time_s"].iloc[0] == 209
    assert df["speed_mps"].iloc[0] == 0 and df["speed_mps"].iloc[-1] == 0
