"""Variants of an agent under the seed's settings, side by side (docs/train.md, "The seed's settings").

    python -m hevems_dev.probes.paper_variants SEEDS EPISODES WORKERS 'NAME=AGENT[:KEY=VALUE,...]' ...

Each variant is `experiment=paper agent=AGENT` plus its overrides, trained on the training cycle
of `hev bench convergence` (or CYCLE=NAME) for EPISODES episodes per seed 0..SEEDS-1, and counted by that bench's
functions (first greedy evaluation within 5 % / 3 % of DP while charge-sustaining; final gap).
`hevems_dev.probes.eps_mixing` is one such set. JOURNAL=FILE: where each finished run is appended.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from hevems_cli.bench import convergence


def run(variants: dict, seeds: int, episodes: int, workers: int, journal: Path, cycle: list[str] | None = None) -> str:
    """The variants' table (`hev bench convergence`'s, one row per variant); `cycle`: overrides
    choosing the training cycle (default: CYCLE=NAME, else the bench's)."""
    os.environ["HEV_NO_PROGRESS"] = "1"
    if cycle is None:
        cycle = [f"cycle={os.environ['CYCLE']}"] if os.environ.get("CYCLE") else convergence.cycle_overrides(False, Path("."))
    jobs = [(agent, name, seed, [*convergence.job_overrides(agent, "paper", seed, episodes, cycle), *extra])
            for name, (agent, extra) in variants.items() for seed in range(seeds)]
    convergence.warm_dp(jobs)
    journal.unlink(missing_ok=True)
    runs = convergence.run_jobs(jobs, workers, journal)
    head = f"experiment=paper, {' '.join(cycle)}, {episodes} episodes, seeds 0..{seeds - 1}\n"
    return head + convergence.table(convergence.summary_rows(runs)).replace("| signal |", "| variant |")


def parse(spec: str) -> tuple[str, tuple[str, list[str]]]:
    """'NAME=AGENT:K=V,K=[a,b]' -> (NAME, (AGENT, ['K=V', 'K=[a,b]']))."""
    name, _, rest = spec.partition("=")
    agent, _, ovs = rest.partition(":")
    out: list[str] = []
    for piece in (o for o in ovs.split(",") if o):  # a piece without "=" continues a list value
        if "=" in piece or not out:
            out.append(piece)
        else:
            out[-1] += "," + piece
    return name, (agent, out)


def main(argv: list[str]) -> None:
    seeds, episodes, workers = (int(x) for x in argv[:3])
    variants = dict(parse(s) for s in argv[3:])
    print(run(variants, seeds, episodes, workers, Path(os.environ.get("JOURNAL", "/tmp/paper_variants.jsonl"))))


if __name__ == "__main__":
    main(sys.argv[1:])
