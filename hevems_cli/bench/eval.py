"""`hev bench eval`: per-step decision latency of a policy, eager and exported, against the rule.

One decision = the current step's raw features (speed, acceleration, SoC, demand, ...) in, the
requested engine power (a Python float, W) out, batch size 1, one torch thread, timed call by call
with `perf_counter_ns` over every step of a cycle (UDDS; `--quick`: NYCC), repeated. Variants:

- `rule` (baseline): the rule-based controller's decision (`controllers.rule`), pure Python.
- `policy eager (hev eval)`: `Policy.engine_power_w(steps, k, soc)`, what `hev eval` runs: the
  observation from the training environment's numba kernel, then the torch network.
- `module eager`: the export module (normalisation in the graph) called on a raw feature row.
- `TorchScript`, `torch.export`: the files `hev export` writes, loaded back.
- `ONNX Runtime`: only when `onnxruntime` is installed (it is not a dependency).

The networks have the default architecture of `hev train` (AgentConfig.hidden, EnvConfig.features)
with seeded random weights: latency depends on the architecture, not on the weights. Target:
< 100 µs per decision (SPEC / issue 6). `x rule` is the ratio of the median decision time per pass
over the cycle (`--repeats` passes, default 5; 3 with --quick) to the rule's median in the same
pass, shown as median [min, max] over the passes (medians: one descheduled call of a busy machine
would otherwise dominate a pass's mean of sub-microsecond rule decisions).
"""

from __future__ import annotations

import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from hevems_cli.bench.harness import machine, python, spread, spread_text, version

TARGET_US = 100.0


def _machine() -> str:
    return machine(python(), version(torch), f"torch threads {torch.get_num_threads()}")


def _time(decide, ks, socs, repeats: int) -> np.ndarray:
    for k in ks[: min(50, len(ks))]:  # warm-up
        decide(k, socs[k])
    ns = np.empty(repeats * len(ks), dtype=np.int64)
    i = 0
    clock = time.perf_counter_ns
    for _ in range(repeats):
        for k in ks:
            t0 = clock()
            decide(k, socs[k])
            ns[i] = clock() - t0
            i += 1
    return ns / 1000.0


def _policies():
    from hevems_cli.agents.dql import QNetwork
    from hevems_cli.agents.networks import Actor
    from hevems_cli.agents.policy import Policy
    from hevems_cli.configs.train import DDPGConfig, DQLConfig, EnvConfig
    from hevems_cli.env.core import obs_spec

    a, env = DDPGConfig(), EnvConfig()
    spec = obs_spec(env, 0.6)
    torch.manual_seed(0)
    base = {"hidden": list(a.hidden), "obs_dim": spec.dim, "observation": spec.to_dict()}
    hi = 57000.0
    p_on = float(getattr(a, "p_on_min_w", 0.0))
    actor = Policy(Actor(spec.dim, list(a.hidden), a.action_low_w, hi, p_on),
                   {**base, "agent": "ddpg", "kind": "actor", "action_low_w": a.action_low_w, "action_high_w": hi,
                    "p_on_min_w": p_on})
    levels = np.linspace(0.0, hi, DQLConfig().n_actions)
    q = Policy(QNetwork(spec.dim, list(a.hidden), levels),
               {**base, "agent": "dql", "kind": "q", "levels_w": [float(x) for x in levels]})
    return {"DDPG actor": actor, "DQL Q-network": q}


def _module_decider(mod, features, steps):
    from hevems_cli.export import raw_features

    table = np.array([raw_features(features, steps, k, 0.0) for k in range(steps.n)], dtype=np.float32)
    soc_col = features.index("soc") if "soc" in features else None
    row = np.zeros((1, len(features)), dtype=np.float32)
    x = torch.from_numpy(row)

    def decide(k, soc):
        row[0] = table[k]
        if soc_col is not None:
            row[0, soc_col] = soc
        return mod(x).item()  # timed inside torch.inference_mode() (see add)

    return decide


def _ort_decider(path, features, steps):
    import onnxruntime as ort

    from hevems_cli.export import raw_features

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    sess = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    table = np.array([raw_features(features, steps, k, 0.0) for k in range(steps.n)], dtype=np.float32)
    soc_col = features.index("soc") if "soc" in features else None
    row = np.zeros((1, len(features)), dtype=np.float32)

    def decide(k, soc):
        row[0] = table[k]
        if soc_col is not None:
            row[0, soc_col] = soc
        return float(sess.run(None, {"features": row})[0][0])

    return decide


def main(json_path: str | None = None, quick: bool = False, repeats: int | None = None) -> dict:
    from hevems_cli import export
    from hevems_cli.configs.common import VehicleConfig
    from hevems_cli.configs.simulate import RuleControllerConfig
    from hevems_cli.controllers.rule import rule_policy
    from hevems_cli.cycles import Cycle
    from hevems_cli.model.api import prepare_steps, rollout
    from hevems_cli.model.build import build_powertrain

    torch.set_num_threads(1)
    cycle_name = "nycc" if quick else "udds"
    repeats = repeats or (3 if quick else 5)
    pt = build_powertrain(VehicleConfig())
    steps = prepare_steps(pt, Cycle.standard(cycle_name))
    rule = rule_policy(RuleControllerConfig(), steps, pt.pe_max_w)
    # realistic SoC per step: the rule's own trajectory
    socs = rollout(pt, steps, rule, 0.6, 0.6, 500.0)["soc"].to_numpy(float)
    ks = list(range(steps.n))
    command = "hev bench eval" + (" --quick" if quick else "") + f" --repeats {repeats}"
    rows: list[dict] = []

    def add(variant, net, decide, note=""):
        with torch.inference_mode():  # a deployed controller holds no autograd state
            us = _time(decide, ks, socs, repeats)
        rows.append({"variant": variant, "network": net, "mean_us": float(us.mean()),
                     "pass_p50_us": [float(m) for m in np.median(us.reshape(repeats, -1), axis=1)],
                     "p50_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "calls": int(len(us)),
                     "note": note})

    add("rule (baseline)", "-", rule)
    onnx_ok = export.onnx_available()
    try:
        import onnxruntime  # noqa: F401

        ort_ok = onnx_ok
    except ImportError:
        ort_ok = False
    with tempfile.TemporaryDirectory() as tmp:
        for net, policy in _policies().items():
            feats = list(policy.spec.features)
            add("policy eager (hev eval)", net, lambda k, soc, p=policy: p.engine_power_w(steps, k, soc))
            mod = export.exported_module(policy)
            add("module eager", net, _module_decider(mod, feats, steps))
            d = Path(tmp) / net.split()[0]
            export.export_policy(policy, d, source="bench", onnx=ort_ok)
            add("TorchScript", net, _module_decider(export.load_torchscript(d / "policy.torchscript.pt"), feats, steps))
            add("torch.export", net, _module_decider(export.load_export_program(d / "policy.pt2"), feats, steps))
            if ort_ok:
                add("ONNX Runtime", net, _ort_decider(d / "policy.onnx", feats, steps))
    base = rows[0]["mean_us"]
    for r in rows:
        per_pass = [m / b for m, b in zip(r["pass_p50_us"], rows[0]["pass_p50_us"], strict=True)]
        r["x_rule"] = r["mean_us"] / base
        r["x_rule_spread"] = spread(per_pass)
        r["x_rule_text"] = spread_text(per_pass, ".1f")
        r["meets_target"] = r["mean_us"] < TARGET_US if r["network"] != "-" else None

    machine = _machine()
    print(f"machine: {machine}")
    print(f"command: {command}  (cycle {cycle_name}, {steps.n} steps x {repeats} repeats, batch 1)")
    _print_rows(rows, ort_ok, onnx_ok)
    result = {"machine": machine, "command": command, "cycle": cycle_name, "steps": steps.n, "repeats": repeats,
              "target_us": TARGET_US, "rows": rows, "onnxruntime": ort_ok}
    if json_path:
        from hevems_cli.io import write_json_atomic

        write_json_atomic(Path(json_path), result)
        print(f"wrote {json_path}", file=sys.stderr)
    return result


def _print_rows(rows: list[dict], ort_ok: bool, onnx_ok: bool) -> None:
    print("x rule: p50 over the rule's p50, per pass over the cycle: median [min, max] of the passes")
    head = (f"{'variant':<26} {'network':<14} {'mean_us':>9} {'p50_us':>8} {'p99_us':>8} {'x rule':>21}"
            f"  < {TARGET_US:.0f} us")
    print(head)
    print("-" * len(head))
    for r in rows:
        ok = "-" if r["meets_target"] is None else ("yes" if r["meets_target"] else "NO")
        print(f"{r['variant']:<26} {r['network']:<14} {r['mean_us']:>9.2f} {r['p50_us']:>8.2f} {r['p99_us']:>8.2f} "
              f"{r['x_rule_text']:>21}  {ok}")
    if not ort_ok:
        print("ONNX Runtime: not installed (optional), not measured"
              + ("" if onnx_ok else "; ONNX exporter not installed either"))
    nets = [r for r in rows if r["network"] != "-"]
    worst = max(nets, key=lambda r: r["mean_us"])
    print(f"slowest network path: {worst['variant']} {worst['network']} {worst['mean_us']:.1f} us "
          f"({'meets' if worst['mean_us'] < TARGET_US else 'misses'} the {TARGET_US:.0f} us target); "
          f"median over variants {statistics.median(r['mean_us'] for r in nets):.1f} us")


if __name__ == "__main__":  # pragma: no cover
    main(json_path=json.loads(os.environ.get("HEV_BENCH_JSON", "null")), quick="--quick" in sys.argv)
