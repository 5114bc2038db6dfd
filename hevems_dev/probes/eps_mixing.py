"""More epsilon-mixing of DP's actions under the seed's settings (docs/train.md, "Expert guidance, measured").

    python -m hevems_dev.probes.eps_mixing [SEEDS] [EPISODES] [WORKERS]

ddpg_expert with the seed's schedule (eps = 1 * 0.001^p, p = fraction of training done) and with
more mixing (eps = 1 * 0.1^p; eps held at 0.3), against ddpg, each `experiment=paper`
(`hevems_dev.probes.paper_variants`). Defaults: 3 seeds, 16 episodes (`hev bench convergence`'s cut), 1 worker.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from hevems_dev.probes.paper_variants import run

VARIANTS = {
    "ddpg": ("ddpg", []),
    "ddpg_expert seed's eps 0.001^p": ("ddpg_expert", []),
    "ddpg_expert eps 0.1^p": ("ddpg_expert", ["agent.expert_eps_base=0.1"]),
    "ddpg_expert eps 0.3 held": ("ddpg_expert", ["agent.expert_eps0=0.3", "agent.expert_eps_decay=false"]),
}


def main(argv: list[str]) -> None:
    given = [int(a) for a in argv[:3]]
    seeds, episodes, workers = given + [3, 16, 1][len(given):]
    print(run(VARIANTS, seeds, episodes, workers, Path(os.environ.get("JOURNAL", "/tmp/eps_mixing_probe.jsonl"))))


if __name__ == "__main__":
    main(sys.argv[1:])
