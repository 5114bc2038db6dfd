"""What `python -m hevems_dev.docs` does: regenerate the blocks into the files, or (`check`) compare them."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

from hevems_cli.errors import HevError
from hevems_cli.io import atomic_write
from hevems_dev.docs import defaults, markers
from hevems_dev.docs.compare import differences
from hevems_dev.docs.registry import BLOCKS, BY_NAME, FAST, PROSE, Block
from hevems_dev.docs.runs import Runs


@dataclass
class Options:
    root: Path
    check: bool = False
    only: tuple[str, ...] = ()
    slow: bool = False
    quick: bool = False
    from_dir: Path | None = None


def caption(block: Block, commands: tuple[str, ...], runs: Runs) -> str:
    made = ", ".join(f"`{c}`" for c in commands)
    tol = None if block.rel_tol is None else (
        "exactly" if block.rel_tol == 0 else f"numbers within {block.rel_tol:.2g} relative")
    if block.kind == FAST:
        return (f"*Made by {made}; `python -m hevems_dev.docs --only {block.name}` rewrites this block, "
                f"`make docs-check` re-runs it ({tol}).*")
    checked = ("not checked: timings and training vary run to run" if tol is None else
               f"slow: `python -m hevems_dev.docs --check --slow` re-runs it, {tol}")
    return f"*Made by {made} {runs.stamp()}; `python -m hevems_dev.docs --slow --only {block.name}` rewrites this block ({checked}).*"


def render(block: Block, runs: Runs) -> str:
    made = block.produce(runs)
    return f"{caption(block, made.commands, runs)}\n\n{made.body}\n"


def selected(opts: Options) -> list[Block]:
    unknown = [n for n in opts.only if n not in BY_NAME]
    if unknown:
        raise HevError(f"--only: no block {', '.join(unknown)} (blocks: {', '.join(BY_NAME)})")
    chosen = [BY_NAME[n] for n in opts.only] if opts.only else [b for b in BLOCKS if b.kind == FAST or opts.slow]
    if opts.check:  # a block without a tolerance cannot be compared with a fresh run
        named = [n for n in opts.only if BY_NAME[n].rel_tol is None]
        if named:
            raise HevError(f"--check: {', '.join(named)} cannot be compared with a fresh run (timings, "
                           "training); regenerate with `python -m hevems_dev.docs --slow --only NAME`")
        return [b for b in chosen if b.rel_tol is not None]
    return chosen


def prose_files(root: Path) -> list[Path]:
    return sorted({p for pattern in PROSE for p in root.glob(pattern)})


def check_markers(root: Path) -> list[str]:
    """Every registered block has its markers in its file, and no file has a block nobody makes."""
    problems = []
    for path in prose_files(root):
        rel = str(path.relative_to(root))
        for name in markers.read_file_blocks(path):
            if name not in BY_NAME or BY_NAME[name].path != rel:
                problems.append(f"{rel}: block {name!r} is not made by any command (hevems_dev/docs/registry.py)")
    for b in BLOCKS:
        if b.name not in markers.read_file_blocks(root / b.path):
            problems.append(f"{b.path}: block {b.name!r} has no markers")
    return problems


def check_block(block: Block, runs: Runs, root: Path) -> list[str]:
    """What differs between the block in its file and a fresh run; a slow block's caption (its date,
    commit and machine) is left out of the comparison."""
    old = markers.read_file_blocks(root / block.path)[block.name]
    new = render(block, runs)
    if block.kind != FAST:
        old, new = old.split("\n", 1)[-1], new.split("\n", 1)[-1]
    return [f"{block.path} [{block.name}] {d}" for d in differences(old, new, block.rel_tol)]


def write_block(block: Block, runs: Runs, root: Path) -> bool:
    path = root / block.path
    body = render(block, runs)  # minutes for a slow block: the file is read after, edits made meanwhile kept
    text = path.read_text(encoding="utf-8")
    new = markers.replace_block(text, block.name, body, str(path))
    if new != text:
        atomic_write(path, lambda tmp: tmp.write_text(new, encoding="utf-8"))
    return new != text


def run(opts: Options, log=print) -> list[str]:
    """Regenerate (or check) the selected blocks; returns the problems found (check mode: the
    differences; both modes: markers and config-default claims)."""
    problems = check_markers(opts.root)
    runs = Runs(opts.root, quick=opts.quick, from_dir=opts.from_dir)
    try:
        for block in selected(opts):
            if opts.check:
                found = check_block(block, runs, opts.root)
                problems += found
                log(f"{block.path} [{block.name}]: {'differs' if found else 'as documented'}")
            else:
                changed = write_block(block, runs, opts.root)
                log(f"{block.path} [{block.name}]: {'rewritten' if changed else 'unchanged'}")
    finally:
        runs.close()
    claims, wrong = defaults.check_files(prose_files(opts.root), opts.root)
    log(f"config defaults stated in prose: {claims} claim(s), {len(wrong)} contradicted")
    return problems + wrong


def main(opts: Options) -> int:
    try:
        problems = run(opts)
    except HevError as exc:
        print(f"hevems_dev.docs: error: {exc}", file=sys.stderr)
        return 2
    for p in problems:
        print(f"hevems_dev.docs: {p}", file=sys.stderr)
    return 1 if problems else 0
