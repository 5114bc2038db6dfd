"""The benchmarks' spread: median and [min, max] over the repeats of one run (hevems_cli.bench.harness)."""

from __future__ import annotations

from hevems_cli.bench.harness import spread, spread_text
from hevems_cli.bench.train import repeated


def test_spread_is_median_and_range():
    assert spread([3.0, 1.0, 2.0, 10.0]) == {"median": 2.5, "min": 1.0, "max": 10.0, "n": 4}
    assert spread_text([3.0, 1.0, 2.0], ".1f") == "2.0 [1.0, 3.0]"
    assert spread_text([4.25]) == "4.25"  # one repeat: no range to show


def test_repeated_takes_each_ratio_within_its_repeat():
    calls = iter([[{"what": "a", "v": 10.0, "x": 1.0}, {"what": "b", "v": 30.0, "x": 3.0}],
                  [{"what": "a", "v": 20.0, "x": 1.0}, {"what": "b", "v": 20.0, "x": 1.0}],
                  [{"what": "a", "v": 40.0, "x": 1.0}, {"what": "b", "v": 80.0, "x": 2.0}],
                  [{"what": "a", "v": 0.0, "x": 1.0}, {"what": "b", "v": 0.0, "x": 99.0}]])
    rows = repeated(lambda: next(calls), 3, ("what", "what"), "v", "x", warm_up=True)
    # the warm-up (first call) is discarded: b's ratios are 1, 2, 99
    assert [r["v"] for r in rows] == [20.0, 20.0]
    assert rows[1]["x_spread"] == {"median": 2.0, "min": 1.0, "max": 99.0, "n": 3}
    assert rows[1]["x_text"] == "2.00 [1.00, 99.00]"
