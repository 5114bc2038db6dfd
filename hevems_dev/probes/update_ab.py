"""CPU microseconds per gradient update of each agent, for several source trees taking turns
(BENCHMARKS.md, "Agent updates").

    python -m hevems_dev.probes.update_ab TURNS LABEL=TREE [LABEL=TREE ...] [--updates=N]

TREE is a source tree put first on PYTHONPATH, its `pipelines/` as `hevems_pipelines`
(`_turns.tree_pythonpath`; e.g. `git archive COMMIT | tar -x -C DIR`). Each turn
runs one process per tree, in the order given. The process builds each agent from its schema's
defaults (TD3: DDPG with twin critics, a delayed actor and target smoothing), fills a 20,000-row
replay with seeded random rows, makes 50 untimed updates and then N timed ones (default 1000),
timed as process CPU on one torch thread. It needs only `make_agent` and the agent schemas, so
older trees run it too; that is why it does not call `hev bench train`'s `bench_updates`, whose
replay it fills alike but which times wall seconds, has no TD3 row, and may change with the tree.

The table gives each tree's median and, against the first tree, the median [min, max] of the ratios
turn by turn. The machine's speed drifts between turns more than within one.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys

from hevems_dev.probes._turns import take_turns, tree_pythonpath, turns_and_trees

AGENTS = ("ddpg", "ddpg_expert", "dql", "td3")

CHILD = """
import json, sys, time
import numpy as np, torch
from hevems_cli.agents.registry import make_agent
from hevems_cli.configs.train import AGENT_SCHEMAS, AgentName
torch.set_num_threads(1)
n_updates, out = int(sys.argv[1]), {}
for label in sys.argv[2].split(","):
    name, extra = (("ddpg", {"twin_critics": True, "policy_delay": 2, "target_noise_std": 0.2})
                   if label == "td3" else (label, {}))
    rng = np.random.default_rng(0)
    agent = make_agent(AGENT_SCHEMAS[AgentName(name)](memory_size=20000, **extra), 4, 57000.0, 1)
    m = 20000
    actions = rng.integers(0, 24, m) if name == "dql" else rng.uniform(-1, 1, m)
    agent.replay.add(rng.normal(size=(m, 4)), actions, -rng.random(m), rng.normal(size=(m, 4)), np.zeros(m),
                     rng.uniform(-1, 1, m))
    for _ in range(50):
        agent.update(rng, 0.1)
    c0 = time.process_time()
    for _ in range(n_updates):
        agent.update(rng, 0.1)
    out[label] = (time.process_time() - c0) / n_updates * 1e6
print(json.dumps(out))
"""


def _turn(tree: str, n_updates: int) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=tree_pythonpath(tree))
    res = subprocess.run([sys.executable, "-c", CHILD, str(n_updates), ",".join(AGENTS)], cwd=tree, env=env,
                         capture_output=True, text=True)
    if res.returncode != 0:
        raise SystemExit(f"{tree}: the update probe failed: {res.stderr.strip()[-500:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv: list[str]) -> None:
    given = [int(a.split("=", 1)[1]) for a in argv if a.startswith("--updates=")]
    n_updates = given[-1] if given else 1000
    argv = [a for a in argv if not a.startswith("--updates=")]
    turns, trees = turns_and_trees(argv)
    runs, load = take_turns(trees, turns, lambda tree: _turn(tree, n_updates))
    first = next(iter(trees))
    print(f"{n_updates} updates of each agent, {turns} turn(s) taking turns, {load}; CPU us per update, "
          f"median; ratio to {first}: median [min, max] by turn")
    print("| agent | " + " | ".join(trees) + " | " + " | ".join(f"{t} / {first}" for t in list(trees)[1:]) + " |")
    print("|---|" + "---:|" * (2 * len(trees) - 1))
    for agent in AGENTS:
        cells = [f"{statistics.median(r[agent] for r in runs[label]):,.0f}" for label in trees]
        for label in list(trees)[1:]:
            ratios = [b[agent] / a[agent] for a, b in zip(runs[first], runs[label], strict=True)]
            cells.append(f"{statistics.median(ratios):.2f} [{min(ratios):.2f}, {max(ratios):.2f}]")
        print(f"| {agent} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
