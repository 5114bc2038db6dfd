"""The exact step optimum of price signals of any shape, scored by `hev eval` and the item-2 bounds
(docs/train.md, "Charge sustaining on trips of vehicles never seen").

    CYCLES=cycle1,cycle2,<trips> python -m hevems_dev.probes.signal_shape NAME=EXPR [...]
    python -m hevems_dev.probes.signal_shape --score [NAME ...]

Each EXPR is the price of charge lambda (g per unit SoC) as a Python expression of what a causal
controller knows at the step: `soc`, `ref` (SoC_ref), `v` (speed at the step's end, m/s), `ke` (the
SoC its kinetic energy is worth, m v^2 / (2 Q V_oc)), `t` (s since the trip's start), `I` (the
integral of max(SoC_ref - SoC, 0) dt so far, s), and `L0` (362.9 g, the vehicle's lambda_0); e.g.
`lin=L0+2000*(ref+0.0075-soc)` is the agents' default signal. The policy is the ECMS argmin of
fuel - lambda dSoC over a 250 W grid (`model.equivalence_factor.ecms_engine_power`, the kernel every
controller uses): what an agent trained with gamma = 0 on that signal has as its step optimum. The
variants are registered as extra `hev eval` methods in this process (tracking off; runs under
/tmp/signal_shape_probe/, each run replacing the last). `--score` then prints, for the last run's
variants (or the NAMEs given), over the 15 held-out trips of
conf/split/leave_vehicles_out.yaml, how many end within +-0.02 of SoC_0, how many cost at most
1.05 x DP's Eq. 10 cost, both, the medians, and cycle1 / cycle2 (% of DP / final SoC / cost ratio).
"""
from __future__ import annotations

import json
import math
import os
import statistics
import sys
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from hevems_cli.model import powertrain
from hevems_cli.model.equivalence_factor import ecms_engine_power, engine_g_per_soc, kinetic_soc_per_m2ps2
from hevems_cli.paths import CONF_DIR
from hevems_dev.probes._eval import eval_cycles, register

OUT = Path("/tmp/signal_shape_probe")
HELD_OUT = list(OmegaConf.load(CONF_DIR / "split" / "leave_vehicles_out.yaml").held_out)


def shaped_policy(expr: str):
    """`factory(case) -> policy(k, soc) -> W`: the ECMS argmin at the price `expr` (the module docstring)."""
    code = compile(expr, expr, "eval")

    def factory(case):
        pt, st, ref = case.pt, case.steps, case.cfg.problem.soc_ref
        ke = kinetic_soc_per_m2ps2(pt) * st.v1_mps ** 2
        l0, out = engine_g_per_soc(pt), np.zeros(powertrain.SPLIT_FIELDS)
        state = {"I": 0.0, "t": 0.0}

        def policy(k: int, soc: float) -> float:
            if k == 0:
                state.update(I=0.0, t=0.0)
            dt = float(st.dt_s[k])
            names = dict(soc=soc, ref=ref, v=float(st.v1_mps[k]), ke=float(ke[k]), L0=l0, **state)
            lam = eval(code, {"math": math, "max": max, "min": min, "abs": abs}, names)
            state["I"] += max(ref - soc, 0.0) * dt
            state["t"] += dt
            pe = ecms_engine_power(pt, st.vbar_mps[k], st.force_n[k], st.p_demand_w[k], dt, soc, lam,
                                   250.0, False, 0.0, 1.0, out)
            return max(pe, 0.0)

        return policy

    return factory


def score(names: list[str], out: Path = OUT, held_out: list[str] = HELD_OUT) -> None:
    """The table of the module docstring, from the `hev eval` runs under `out`."""
    rows = {c: json.loads((out / c / "summary.json").read_text())["methods"] for c in [*held_out, "cycle1", "cycle2"]}
    names = names or [m for m in rows[held_out[0]] if m != "dp"]
    print("| signal | within +-0.02 | cost <= 1.05 | both | cost / DP, median | % of DP, median | misses | cycle1 | cycle2 |")
    print("|---|---:|---:|---:|---:|---:|---|---|---|")
    for m in names:
        within = cheap = both = 0
        costs, pcts, misses = [], [], []
        for c in held_out:
            r, dp = rows[c][m], rows[c]["dp"]
            ok_soc, ratio = abs(r["soc_final"] - 0.6) <= 0.02, r["cost_total"] / dp["cost_total"]
            within += ok_soc
            cheap += ratio <= 1.05
            both += ok_soc and ratio <= 1.05
            if not (ok_soc and ratio <= 1.05):
                misses.append(f"{c[-6:]} {r['soc_final']:.3f}/{ratio:.3f}")
            costs.append(ratio)
            pcts.append(r["pct_of_dp"])

        def cell(c, m=m):
            r, dp = rows[c][m], rows[c]["dp"]
            return f"{r['pct_of_dp']:.2f} / {r['soc_final']:.3f} / {r['cost_total'] / dp['cost_total']:.3f}"
        print(f"| {m} | {within} | {cheap} | {both} | {statistics.median(costs):.3f} | {statistics.median(pcts):.2f} "
              f"| {', '.join(misses)} | {cell('cycle1')} | {cell('cycle2')} |")


def main(argv: list[str], cycles: list[str] | None = None, out: Path = OUT) -> None:
    if argv[:1] == ["--score"]:
        score(argv[1:], out)
        return
    for arg in argv:
        name, expr = arg.split("=", 1)
        register(name, shaped_policy(expr))
    eval_cycles(cycles or os.environ.get("CYCLES", "cycle2").split(","), out)


if __name__ == "__main__":
    main(sys.argv[1:])
