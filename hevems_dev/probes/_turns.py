"""What the A/B probes share (`startup_ab`, `update_ab`): source trees given as LABEL=TREE, measured
taking turns (each turn runs every tree once, in the order given), so that the machine's drift
falls on all of them alike."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def turns_and_trees(argv: list[str]) -> tuple[int, dict[str, str]]:
    """`TURNS LABEL=TREE [LABEL=TREE ...]` -> (turns, {label: tree}), in the order given."""
    return int(argv[0]), dict(a.split("=", 1) for a in argv[1:])


def take_turns(trees: dict[str, str], turns: int, measure: Callable[[str], T]) -> tuple[dict[str, list[T]], str]:
    """Each tree's measurements over `turns` turns, and the load averages before and after."""
    load0 = os.getloadavg()
    runs: dict[str, list[T]] = {label: [] for label in trees}
    for _ in range(turns):
        for label, tree in trees.items():
            runs[label].append(measure(tree))
    return runs, f"load average {load0[0]:.2f} before, {os.getloadavg()[0]:.2f} after"
