"""Variants of an agent under the seed's settings, side by side (docs/train.md, "The seed's settings").

    python tools/paper_variants.py SEEDS EPISODES WORKERS 'NAME=AGENT[:KEY=VALUE,...]' ...

Each variant is `experiment=paper agent=AGENT` plus its overrides, trained on the training cycle
of `hev bench convergence` (or CYCLE=NAME) for EPISODES episodes per seed 0..SEEDS-1, and counted by that bench's
functions (first greedy evaluation within 5 % / 3 % of DP while charge-sustaining; final gap).
`tools/eps_mixing_probe.py` is one such set.
"""
import os
import sys
from pathlib import Path

from hevems_cli.bench import convergence as C


def run(variants: dict, seeds: int, episodes: int, workers: int, journal: Path) -> str:
    os.environ["HEV_NO_PROGRESS"] = "1"
    cycle = [f"cycle={os.environ['CYCLE']}"] if os.environ.get("CYCLE") else C._cycle_overrides(False, Path("."))
    jobs = [(agent, name, seed, [*C.job_overrides(agent, "paper", seed, episodes, cycle), *extra])
            for name, (agent, extra) in variants.items() for seed in range(seeds)]
    C.warm_dp(jobs)
    journal.unlink(missing_ok=True)
    runs = C.run_jobs(jobs, workers, journal)
    head = f"experiment=paper, {' '.join(cycle)}, {episodes} episodes, seeds 0..{seeds - 1}\n"
    return head + C.table(C.summary_rows(runs)).replace("| signal |", "| variant |")


def parse(spec: str) -> tuple[str, tuple[str, list[str]]]:
    name, _, rest = spec.partition("=")
    agent, _, ovs = rest.partition(":")
    out: list[str] = []
    for piece in (o for o in ovs.split(",") if o):  # a piece without "=" continues a list value
        if "=" in piece or not out:
            out.append(piece)
        else:
            out[-1] += "," + piece
    return name, (agent, out)


if __name__ == "__main__":
    seeds, episodes, workers = (int(x) for x in sys.argv[1:4])
    variants = dict(parse(s) for s in sys.argv[4:])
    print(run(variants, seeds, episodes, workers, Path(os.environ.get("JOURNAL", "/tmp/paper_variants.jsonl"))))
