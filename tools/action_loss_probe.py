"""Where a trained agent loses to ECMS (docs/train.md, "The action").

    CYCLES=cycle2 python tools/action_loss_probe.py AGENT [train overrides ...]

Trains AGENT with experiment=demo on cycle1 (tracking off), then runs `hev eval` on each cycle with three
extra methods registered in this process: the deployed actor, the trained critic's own argmax over a
250 W grid of engine powers (power actions only), and the exact argmin of the training signal.
"""
import os
import sys
import time

import numpy as np
import torch

from hevems_cli.agents.policy import Policy
from hevems_cli.agents.train import train
from hevems_cli.configs import compose_typed
from hevems_cli.configs.simulate import EcmsConfig
from hevems_cli.controllers.ecms import ecms_policy
from hevems_cli.env.equivalence import action_meta
from hevems_cli.evaluation import baselines as B
from pipelines.runner import run_hydra

CYCLES = os.environ.get("CYCLES", "cycle2").split(",")
extra = sys.argv[2:]
agent_name = sys.argv[1]
cfg = compose_typed("train", [f"agent={agent_name}", "experiment=demo", "cycle=cycle1", "tracking.enabled=false", "train.plots=false", *extra])
t0 = time.time()
res = train(cfg)
print("train s", time.time() - t0, "summary gap", res.summary.get("gap_to_dp_pct"), res.summary.get("soc_final"))
agent = res.agent
pol = Policy.from_agent(agent, agent_name, list(cfg.agent.hidden), res.spec, action_meta(cfg.env, res.data.pt))
B.BASELINES["actor"] = B.Baseline("actor", "tab:blue", B.policy_baseline(lambda case: pol.controller(case.steps, case.pt)))
if hasattr(agent, "critic") and not pol.equivalence:
    cands_w = np.concatenate([[agent.off_request_w], np.arange(agent.amap.p_on_w, agent.high_w + 1, 250.0)])
    u = torch.as_tensor(agent.to_unit(cands_w), dtype=torch.float32)
    def factory(case):
        steps = case.steps
        def policy(k, soc):
            obs = torch.as_tensor(pol.observation(steps, k, soc)[None], dtype=torch.float32).repeat(len(u), 1)
            with torch.no_grad():
                q = agent.critic(obs, u)
            return float(cands_w[int(q.argmax())])
        return policy
    B.BASELINES["critic_argmax"] = B.Baseline("critic_argmax", "tab:red", B.policy_baseline(factory))
e = cfg.env
lam = e.shaping_scale * 362.9
def shaped_ecms(case):
    ec = EcmsConfig(lambda0_source="value", lambda0_g_per_soc=lam, k_p=e.shaping_k_p_g, k_window=0.0, soc_low=0.0, soc_high=1.0, grid_step_w=100.0)
    class P:  # target soc_ref + offset
        soc_ref = case.cfg.problem.soc_ref + e.shaping_soc_offset
        soc_initial = case.cfg.problem.soc_initial
    return ecms_policy(ec, case.pt, case.steps, P)
B.BASELINES["ecms_shaping"] = B.Baseline("ecms_shaping", "tab:green", B.policy_baseline(shaped_ecms))
for cyc in CYCLES:
    sel = [f"cycle={cyc}"] if not cyc.startswith("cmap") else ["cycle=catalog", f"cycle.trip_id={cyc}"]
    try:
      run_hydra("eval", [*sel, "tracking.enabled=false", f"hydra.run.dir=/tmp/diag/{agent_name}_{cyc}_{abs(hash(tuple(extra)))}", "eval.plots=false" ])
    except SystemExit as e:
      print("exit", e)
