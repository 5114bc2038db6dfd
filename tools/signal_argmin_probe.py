"""The exact step optimum of a feedback training signal, scored by `hev eval` (docs/train.md, "The action").

    CYCLES=cycle1,cycle2 python tools/signal_argmin_probe.py SCALE,K_P,OFFSET [...]

For each SCALE,K_P,OFFSET: ECMS with lambda = SCALE * 362.9 g (the Prius's engine_g_per_soc) + K_P
(SoC_ref + OFFSET - SoC), no SoC window, 250 W grid, i.e. the argmin of fuel - lambda(SoC) dSoC, which
an agent trained with gamma = 0 on `env.shaping=feedback` with those keys has as its step optimum. It is
registered as an extra method of `hev eval` in this process (tracking off) and printed in its table.
"""
import os
import sys

from hevems_cli.configs.simulate import EcmsConfig
from hevems_cli.controllers.ecms import ecms_policy
from hevems_cli.evaluation import baselines as B
from pipelines.runner import run_hydra

variants = [tuple(float(x) for x in v.split(",")) for v in sys.argv[1:]]
def make(scale, kp, off):
    def f(case):
        ec = EcmsConfig(lambda0_source="value", lambda0_g_per_soc=scale * 362.9, k_p=kp, k_window=0.0, soc_low=0.0, soc_high=1.0, grid_step_w=250.0)
        class P:
            soc_ref = case.cfg.problem.soc_ref + off
            soc_initial = case.cfg.problem.soc_initial
        return ecms_policy(ec, case.pt, case.steps, P)
    return f
for v in variants:
    n = "s{:g}_k{:g}_o{:g}".format(*v)
    B.BASELINES[n] = B.Baseline(n, "tab:green", B.policy_baseline(make(*v)))
for cyc in os.environ.get("CYCLES", "cycle2").split(","):
    sel = [f"cycle={cyc}"] if not cyc.startswith("cmap") else ["cycle=catalog", f"cycle.trip_id={cyc}"]
    print("==", cyc)
    try:
        run_hydra("eval", [*sel, "tracking.enabled=false", f"hydra.run.dir=/tmp/diag/probe_{cyc}", "eval.plots=false"])
    except SystemExit as e:  # the stage exits; go on with the next cycle
        print("exit", e)
