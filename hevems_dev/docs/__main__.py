"""`python -m hevems_dev.docs [--check] [--slow] [--quick] [--only NAME ...] [--from DIR] [--root DIR]`:
regenerate (or check) the generated blocks of README.md, BENCHMARKS.md and docs/*.md from fresh runs.
Exit 0 when done (or nothing differs), 1 when `--check` finds a difference, 2 on an error."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hevems_dev.docs import driver


def parse(argv: list[str] | None = None) -> driver.Options:
    ap = argparse.ArgumentParser(prog="python -m hevems_dev.docs", description=(__doc__ or "").split("\n")[1])
    ap.add_argument("--check", action="store_true", help="re-run the fast blocks and report what differs "
                    "(exit 1), writing nothing")
    ap.add_argument("--only", action="append", default=[], metavar="NAME", help="this block only (repeatable)")
    ap.add_argument("--slow", action="store_true", help="also the slow blocks: demo and benchmarks")
    ap.add_argument("--quick", action="store_true", help="slow blocks: the benchmarks' --quick variants")
    ap.add_argument("--from", dest="from_dir", metavar="DIR", help="demo block: an existing `hev demo` output "
                    "folder (outputs/demo/<time>) or eval run folder instead of a new run")
    ap.add_argument("--root", default=".", help="the repository whose README.md, BENCHMARKS.md, docs/ to update")
    a = ap.parse_args(argv)
    return driver.Options(root=Path(a.root).resolve(), check=a.check, only=tuple(a.only), slow=a.slow,
                          quick=a.quick, from_dir=Path(a.from_dir).resolve() if a.from_dir else None)


def main(argv: list[str] | None = None) -> int:
    return driver.main(parse(argv))


if __name__ == "__main__":
    sys.exit(main())
