"""The share f of kinetic energy a stop returns to the battery, per cycle (docs/controllers.md,
"Anticipating regeneration").

    python -m hevems_dev.probes.regen_fraction cycle1 cycle2 udds

Over each maximal run of braking steps (P_d <= 0, where the model forces the engine off), the SoC
gained against the kinetic energy lost, m (v_start^2 - v_end^2) / (2 Q V_oc); the rollout keeps the
engine off on traction steps too (the braking steps do not depend on it but through the SoC).
"""

from __future__ import annotations

import sys

from hevems_cli.configs.common import VehicleConfig
from hevems_cli.controllers.ecms import named_cycle
from hevems_cli.model.api import prepare_steps, rollout
from hevems_cli.model.build import build_powertrain
from hevems_cli.model.equivalence_factor import kinetic_soc_per_m2ps2


def braking_runs(brake):
    """(first, last) step of each maximal run of True in `brake`."""
    k, n = 0, len(brake)
    while k < n:
        if not brake[k]:
            k += 1
            continue
        j = k
        while j < n and brake[j]:
            j += 1
        yield k, j - 1
        k = j


def regen_fraction(pt, cycle) -> tuple[float, float]:
    """(SoC regenerated, SoC worth of kinetic energy lost) over the braking runs of `cycle`."""
    c = kinetic_soc_per_m2ps2(pt)
    steps = prepare_steps(pt, cycle, "raise")
    traj = rollout(pt, steps, lambda k, soc: 0.0, 0.6, 0.6, 500.0)
    soc, soc_next = traj["soc"].to_numpy(), traj["soc_next"].to_numpy()
    gained = lost = 0.0
    for first, last in braking_runs(steps.p_demand_w <= 0):
        gained += soc_next[last] - soc[first]
        lost += c * (steps.v0_mps[first] ** 2 - steps.v1_mps[last] ** 2)
    return float(gained), float(lost)


def main(argv: list[str]) -> None:
    pt = build_powertrain(VehicleConfig())
    for name in argv:
        gained, lost = regen_fraction(pt, named_cycle(name))
        print(f"{name}: regenerated {gained:.4f} SoC of {lost:.4f} kinetic, f = {gained / lost:.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
