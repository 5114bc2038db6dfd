"""The exact step optimum of a feedback training signal, scored by `hev eval` (docs/train.md, "The action").

    CYCLES=cycle1,cycle2 python -m hevems_dev.probes.signal_argmin SCALE,K_P,OFFSET[,KINETIC[,HIGH,K_HIGH]] [...]

For each SCALE,K_P,OFFSET: ECMS with lambda = SCALE * 362.9 g (the Prius's engine_g_per_soc) + K_P
(SoC_ref + OFFSET - SoC - KINETIC m v^2 / (2 Q V_oc)) (KINETIC, default 0) and, with HIGH,K_HIGH, K_HIGH (SoC - SoC_ref - HIGH) more
feedback above SoC_ref + HIGH (else no SoC window), 250 W grid, i.e. the argmin of fuel - lambda(SoC) dSoC, which
an agent trained with gamma = 0 on `env.shaping=feedback` with those keys has as its step optimum. It is
registered as an extra method of `hev eval` in this process (tracking off; runs under
/tmp/signal_argmin_probe/) and printed in its table. CYCLES: names, trip ids (cmap_...) or .csv files.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace

from hevems_cli.configs.simulate import EcmsConfig
from hevems_cli.controllers.ecms import ecms_policy
from hevems_dev.probes._eval import eval_cycles, register

OUT = Path("/tmp/signal_argmin_probe")
L0_G_PER_SOC = 362.9  # the Prius's engine_g_per_soc (docs/controllers.md)


def signal_policy(scale: float, kp: float, off: float, kin: float = 0.0, high_off: float | None = None,
                  k_high: float = 0.0):
    """`factory(case) -> policy(k, soc) -> W`: ECMS at the signal's lambda(SoC) (see the module docstring)."""
    def factory(case):
        high = 1.0 if high_off is None else case.cfg.problem.soc_ref + high_off
        ec = EcmsConfig(lambda0_source="value", lambda0_g_per_soc=scale * L0_G_PER_SOC, k_p=kp, k_window=k_high,
                        soc_low=0.0, soc_high=high, grid_step_w=250.0, kinetic_fraction=kin)
        target = SimpleNamespace(soc_ref=case.cfg.problem.soc_ref + off, soc_initial=case.cfg.problem.soc_initial)
        return ecms_policy(ec, case.pt, case.steps, target)
    return factory


def variant_name(v: tuple[float, ...]) -> str:
    return (f"s{v[0]:g}_k{v[1]:g}_o{v[2]:g}" + (f"_kin{v[3]:g}" if len(v) > 3 else "")
            + (f"_hi{v[4]:g}x{v[5]:g}" if len(v) > 5 else ""))


def main(argv: list[str], cycles: list[str] | None = None, out: Path = OUT, overrides: Sequence[str] = ()) -> None:
    """`overrides`: more `hev eval` overrides (the tests' coarser SDP grid)."""
    for v in (tuple(float(x) for x in a.split(",")) for a in argv):
        register(variant_name(v), signal_policy(*v))
    eval_cycles(cycles or os.environ.get("CYCLES", "cycle2").split(","), out, overrides)


if __name__ == "__main__":
    main(sys.argv[1:])
