"""The exact step optimum of a feedback training signal, scored by `hev eval` (docs/train.md, "The action").

    CYCLES=cycle1,cycle2 python tools/signal_argmin_probe.py SCALE,K_P,OFFSET[,KINETIC[,HIGH,K_HIGH]] [...]

For each SCALE,K_P,OFFSET: ECMS with lambda = SCALE * 362.9 g (the Prius's engine_g_per_soc) + K_P
(SoC_ref + OFFSET - SoC - KINETIC m v^2 / (2 Q V_oc)) (KINETIC, default 0) and, with HIGH,K_HIGH, K_HIGH (SoC - SoC_ref - HIGH) more
feedback above SoC_ref + HIGH (else no SoC window), 250 W grid, i.e. the argmin of fuel - lambda(SoC) dSoC, which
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
def make(scale, kp, off, kin=0.0, high_off=None, k_high=0.0):
    def f(case):
        high = 1.0 if high_off is None else case.cfg.problem.soc_ref + high_off
        ec = EcmsConfig(lambda0_source="value", lambda0_g_per_soc=scale * 362.9, k_p=kp, k_window=k_high, soc_low=0.0, soc_high=high,
                        grid_step_w=250.0, kinetic_fraction=kin)
        class P:
            soc_ref = case.cfg.problem.soc_ref + off
            soc_initial = case.cfg.problem.soc_initial
        return ecms_policy(ec, case.pt, case.steps, P)
    return f
for v in variants:
    n = f"s{v[0]:g}_k{v[1]:g}_o{v[2]:g}" + (f"_kin{v[3]:g}" if len(v) > 3 else "") + (f"_hi{v[4]:g}x{v[5]:g}" if len(v) > 5 else "")
    B.BASELINES[n] = B.Baseline(n, "tab:green", B.policy_baseline(make(*v)))
for cyc in os.environ.get("CYCLES", "cycle2").split(","):
    sel = [f"cycle={cyc}"] if not cyc.startswith("cmap") else ["cycle=catalog", f"cycle.trip_id={cyc}"]
    print("==", cyc, flush=True)
    try:
        run_hydra("eval", [*sel, "tracking.enabled=false", f"hydra.run.dir=/tmp/diag/probe_{cyc}", "eval.plots=false"])
    except SystemExit as e:  # the stage exits; go on with the next cycle
        print("exit", e)
