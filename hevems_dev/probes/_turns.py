"""What the A/B probes share (`startup_ab`, `update_ab`): source trees given as LABEL=TREE, measured
taking turns (each turn runs every tree once, in the order given), so that the machine's drift
falls on all of them alike."""

from __future__ import annotations

import hashlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")


def turns_and_trees(argv: list[str]) -> tuple[int, dict[str, str]]:
    """`TURNS LABEL=TREE [LABEL=TREE ...]` -> (turns, {label: tree}), in the order given."""
    return int(argv[0]), dict(a.split("=", 1) for a in argv[1:])


def tree_pythonpath(tree: str) -> str:
    """The PYTHONPATH that imports a source tree's own `hevems_cli` and stage layer. The stage layer is
    the tree's `pipelines/` folder, installed as `hevems_pipelines` (setup.py): with the tree alone on
    the path, `import hevems_pipelines` fell through to the editable install's checkout. A folder in
    the temporary directory (one per tree; nothing is written in the tree) holds a `hevems_pipelines`
    link to the tree's `pipelines/`."""
    root = Path(tree).resolve()
    if (root / "hevems_pipelines").exists() or not (root / "pipelines").is_dir():
        return str(root)
    overlay = Path(tempfile.gettempdir()) / f"hev-probe-{hashlib.sha1(str(root).encode()).hexdigest()[:12]}"
    overlay.mkdir(exist_ok=True)
    link = overlay / "hevems_pipelines"
    if not link.is_symlink():
        link.symlink_to(root / "pipelines", target_is_directory=True)
    return os.pathsep.join((str(root), str(overlay)))


def take_turns(trees: dict[str, str], turns: int, measure: Callable[[str], T]) -> tuple[dict[str, list[T]], str]:
    """Each tree's measurements over `turns` turns, and the load averages before and after."""
    load0 = os.getloadavg()
    runs: dict[str, list[T]] = {label: [] for label in trees}
    for _ in range(turns):
        for label, tree in trees.items():
            runs[label].append(measure(tree))
    return runs, f"load average {load0[0]:.2f} before, {os.getloadavg()[0]:.2f} after"
