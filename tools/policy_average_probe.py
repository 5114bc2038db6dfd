"""The live actor against its target, running averages of its weights and the critic's own greedy
action, in the same run (docs/train.md, "The seed's settings").

    python tools/policy_average_probe.py AGENT SEED EPISODES [OVERRIDE ...]

Trains `experiment=paper agent=AGENT` on cycle1 (or CYCLE=NAME) and, after every episode, moves
exponential averages of the actor's weights towards the actor (one per rate in RATES, default
0.05,0.1,0.2 per episode). At each greedy evaluation (`train.eval_every`) every average is scored
like the actor (the same env, the same SoC-corrected gap to DP), and so is the critic's argmax over
201 unit actions; one JSON line per evaluation.
"""
import copy
import json
import os
import sys

import torch

from hevems_cli.agents.callbacks import crossed
from hevems_cli.agents.loop import Callback
from hevems_cli.agents.results import greedy_eval, totals


class AveragedActors(Callback):
    def __init__(self, rates: list[float]):
        self.rates = rates

    def on_start(self, s) -> None:
        self.avg = {r: copy.deepcopy(s.agent.actor) for r in self.rates}

    def on_round_end(self, s, before: int) -> None:
        with torch.no_grad():
            for r, net in self.avg.items():
                for p, q in zip(s.agent.actor.parameters(), net.parameters(), strict=True):
                    q.lerp_(p, r)
        t, st = s.cfg.train, s.state
        if not (crossed(t.eval_every, before, st.episode) or st.episode >= t.episodes):
            return
        out = {"episode": st.episode}
        live = s.agent.actor
        for name, net in [("live", live), ("target", s.agent.actor_target), *[(f"ema{r}", n) for r, n in self.avg.items()]]:
            s.agent.actor = net
            ev = totals(greedy_eval(s.agent, s.td, s.spec, s.cfg))
            out[name] = [round(ev["gap_to_dp_pct"], 2), round(ev["soc_final"], 3), bool(ev["soc_in_range"])]
        s.agent.actor = live
        if hasattr(s.agent, "critic"):  # the critic's own greedy action: argmax over a fine grid of u
            greedy = s.agent.greedy_unit
            grid = torch.linspace(-1.0, 1.0, 201)

            def critic_argmax(obs):
                with torch.no_grad():
                    o = torch.as_tensor(obs, dtype=torch.float32)
                    q = s.agent.critic(o.repeat_interleave(len(grid), 0), grid.repeat(len(o))).view(len(o), -1)
                    return grid[q.argmax(1)].numpy().astype(float)
            s.agent.greedy_unit = critic_argmax
            ev = totals(greedy_eval(s.agent, s.td, s.spec, s.cfg))
            out["critic_argmax"] = [round(ev["gap_to_dp_pct"], 2), round(ev["soc_final"], 3), bool(ev["soc_in_range"])]
            s.agent.greedy_unit = greedy
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    os.environ["HEV_NO_PROGRESS"] = "1"
    torch.set_num_threads(1)
    from hevems_cli.agents.train import train
    from hevems_cli.configs import compose_typed

    agent, seed, episodes = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    rates = [float(x) for x in os.environ.get("RATES", "0.05,0.1,0.2").split(",")]
    cfg = compose_typed("train", ["experiment=paper", f"agent={agent}", f"seed={seed}", f"train.episodes={episodes}",
                                  f"cycle={os.environ.get('CYCLE', 'cycle1')}", "tracking.enabled=false",
                                  "train.plots=false", "train.threads=1", "dp.progress=false", *sys.argv[4:]])
    r = train(cfg, [AveragedActors(rates)])
    print(json.dumps({"final_live": r.summary["gap_to_dp_pct"], "soc": r.summary["soc_final"],
                      "wall_s": r.summary["train_wall_s"]}), flush=True)
