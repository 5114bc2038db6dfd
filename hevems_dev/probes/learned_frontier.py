"""Issue 26 item 6's frontier: A-ECMS, SDP and trained policies on the 15 held-out trips (docs/train.md,
"Above both classical causal controllers").

    python -m hevems_dev.probes.learned_frontier run OUT [POLICY_DIR ...]   # hev eval per held-out trip
    python -m hevems_dev.probes.learned_frontier score OUT [OUT ...]        # the frontier table

`run`: `hev eval` (tracking off, no figures) on each held-out trip of conf/split/leave_vehicles_out.yaml
with its own `sdp` method (and each variant of SDP_VARIANTS, e.g. 'keyoff_weight_g=1e5;keyoff_weight_g=3e4')
and each SDP_PRICE variant 'K_P,OFFSET[,KEYOFF_WEIGHT_G];...' (ECMS at the SDP's price, `sdp_price_factory`)
registered as extra methods in this process (`hevems_cli.sdp.controller.configured_policy`,
the default driver model and SDP: the chain of the split's `train` trips) and the given policy folders
as `eval.runs`; out/<trip>/summary.json. `score`: per method over every trip (and every OUT, e.g. one
per seed) the median and worst % of DP, the share of runs ending within +-0.02 of SoC_0, the share at
Eq. 10 cost <= 1.05 x DP's, and the median cost / DP's.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import yaml

from hevems_cli.configs.sdp import DriverConfig, SDPGridConfig
from hevems_dev.probes._eval import cycle_args, register

SPLIT = Path(__file__).resolve().parents[2] / "conf" / "split" / "leave_vehicles_out.yaml"


def held_out() -> list[str]:
    return list(yaml.safe_load(SPLIT.read_text())["held_out"])


def sdp_factory(**sdp_keys):
    """`factory(case)`: controller=sdp's policy (default driver model, SDP grids with `sdp_keys`) on the case's trip."""
    def factory(case):
        from hevems_cli.sdp.controller import configured_policy

        cfg = SimpleNamespace(vehicle=case.cfg.vehicle, problem=case.cfg.problem, driver=DriverConfig(),
                              sdp=SDPGridConfig(progress=False, plots=False, **sdp_keys))
        return configured_policy(cfg, case.pt, case.steps)[0]
    return factory


def sdp_price_factory(k_p: float = 0.0, offset: float = 0.0, **sdp_keys):
    """`factory(case)`: ECMS at the SDP's marginal value of charge, lambda = sdp_price(w_k, SoC) + k_p
    (SoC_ref + offset - SoC), 250 W grid: the step optimum of an equivalence action around the SDP's
    price (what `env.features=[..., sdp_price]` hands an agent); `sdp_keys`: sdp.* keys of that SDP."""
    def factory(case):
        from hevems_cli.env.features import configured
        from hevems_cli.model.equivalence_factor import ecms_engine_power
        from hevems_cli.model.powertrain import new_split_buffer

        f = configured(case.cfg.vehicle, case.cfg.problem, DriverConfig(),
                       SDPGridConfig(progress=False, plots=False, **sdp_keys))
        st, wk, out = case.steps, f.state_index(case.steps), new_split_buffer()
        target = case.cfg.problem.soc_ref + offset

        def policy(k, soc):
            x = min(max((soc - f.s0) / f.ds, 0.0), f.price.shape[1] - 1.0)
            j = min(int(x), f.price.shape[1] - 2)
            lam = (1 - (x - j)) * f.price[wk[k], j] + (x - j) * f.price[wk[k], j + 1] + k_p * (target - soc)
            pe = ecms_engine_power(case.pt, st.vbar_mps[k], st.force_n[k], st.p_demand_w[k], st.dt_s[k], soc, lam,
                                   250.0, False, 0.0, 1.0, out)
            return max(pe, 0.0)
        return policy
    return factory


def register_sdp(variants: str) -> None:
    """Each variant of SDP_VARIANTS, 'KEY=VALUE[,KEY=VALUE];...' (sdp.* keys), and of SDP_PRICE; `sdp`
    itself (the defaults) is already a method of every `hev eval` (hevems_cli.evaluation.baselines)."""
    for v in filter(None, variants.split(";")):
        keys = {k: float(x) for k, x in (kv.split("=") for kv in v.split(","))}
        register("sdp_" + "_".join(f"{k}{x:g}" for k, x in keys.items()), sdp_factory(**keys), "tab:olive")
    for v in filter(None, os.environ.get("SDP_PRICE", "").split(";")):
        kp, off, *w = (float(x) for x in v.split(","))
        keys = {"keyoff_weight_g": w[0]} if w else {}
        register(f"sdpprice_k{kp:g}_o{off:g}" + (f"_w{w[0]:g}" if w else ""), sdp_price_factory(kp, off, **keys),
                 "tab:brown")


def run(out: Path, policies: list[str], trips: list[str] | None = None) -> None:
    from hevems_pipelines.runner import run_hydra

    register_sdp(os.environ.get("SDP_VARIANTS", ""))
    runs = "[" + ",".join(str(Path(p).resolve()) for p in policies) + "]"
    for trip in trips or held_out():
        print("==", trip, flush=True)
        try:
            run_hydra("eval", [*cycle_args(trip), "tracking.enabled=false", f"hydra.run.dir={Path(out) / trip}",
                               "eval.plots=false", f"eval.runs={runs}"])
        except SystemExit as e:
            print("exit", e)


def rows(outs: list[Path]) -> dict[str, list[tuple[float, float, float]]]:
    """method -> [(pct_of_dp, |SoC_N - SoC_0|, cost / DP's)] over every trip of every OUT."""
    per: dict[str, list[tuple[float, float, float]]] = {}
    for out in outs:
        for f in sorted(Path(out).glob("*/summary.json")):
            s = json.loads(f.read_text())
            dp_cost = s["methods"]["dp"]["cost_total"]
            for name, m in s["methods"].items():
                per.setdefault(name, []).append((m["pct_of_dp"], abs(m["soc_final"] - s["soc_initial"]),
                                                 m["cost_total"] / dp_cost))
    return per


def score(outs: list[Path]) -> str:
    lines = ["| method | runs | % of DP median | worst | within +-0.02 | cost <= 1.05 x DP | both | cost / DP median |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, r in rows(outs).items():
        a = np.array(r)
        within, cheap = a[:, 1] <= 0.02, a[:, 2] <= 1.05
        lines.append(f"| {name} | {len(a)} | {np.median(a[:, 0]):.2f} | {a[:, 0].min():.2f} | {within.mean():.0%} | "
                     f"{cheap.mean():.0%} | {(within & cheap).mean():.0%} | {np.median(a[:, 2]):.3f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    if sys.argv[1] == "run":
        run(Path(sys.argv[2]), sys.argv[3:])
    else:
        print(score([Path(p) for p in sys.argv[2:]]))
