"""`hev export RUN_ID`: a trained policy as a self-contained network for real-time use.

The exported module takes the *raw* observation features in SI units, one row per decision
(`[B, F]` float32, columns in the order of `export.json`'s `features`: speed m/s = mean speed over
the step, accel m/s², soc (fraction), p_demand W, time_frac = k / N, speed_next m/s), applies the
training normalisation (raw − centre) / scale inside the graph, and returns the requested engine
power in W (`[B]`; ≤ 0 means engine off). DDPG actor: tanh output mapped to [action_low_w,
action_high_w]; DQL: the engine power of the greedy Q level. The powertrain's projection of a
request to the nearest feasible engine power is not part of the network (the vehicle's controller
does that, as `model.api.rollout` does in evaluation).

Files: `policy.torchscript.pt` (TorchScript, frozen; `torch.jit.load`), `policy.pt2` (`torch.export`, the
format PyTorch now recommends), `policy.onnx` (when the ONNX exporter is installed: the `export`
extra), `export.json` (features, units, normalisation, output, source, sha256 of each file, the
largest difference between the exported and the eager policy on a probe set).
"""

from __future__ import annotations

import contextlib
import io
import logging
import sys
import warnings
from pathlib import Path

import numpy as np
import torch
from torch import nn

from hevems_cli.agents import load_policy
from hevems_cli.errors import HevError
from hevems_cli.io import sha256_file, write_json_atomic

FEATURE_UNITS = {"speed": "m/s", "accel": "m/s^2", "soc": "-", "p_demand": "W", "time_frac": "-",
                 "speed_next": "m/s"}
# exported and eager outputs must agree to this (float32 graph vs the float64 action mapping)
AGREE_ATOL_W = 0.5


class ExportedActor(nn.Module):
    """raw features [B, F] -> engine power request W [B] (DDPG actor, normalisation baked in)."""

    def __init__(self, actor: nn.Module, centre: np.ndarray, scale: np.ndarray):
        super().__init__()
        self.actor = actor
        self.register_buffer("centre", torch.as_tensor(centre, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.actor.env_action((x - self.centre) / self.scale)


class ExportedQ(nn.Module):
    """raw features [B, F] -> engine power W [B] of the greedy level (DQL, normalisation baked in)."""

    def __init__(self, qnet: nn.Module, centre: np.ndarray, scale: np.ndarray):
        super().__init__()
        self.net = qnet.net
        self.register_buffer("levels_w", qnet.levels_w.detach().clone().float())
        self.register_buffer("centre", torch.as_tensor(centre, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        q = self.net((x - self.centre) / self.scale)
        return self.levels_w[q.argmax(dim=-1)]


def exported_module(policy) -> nn.Module:
    """The deployable module of a `hevems_cli.agents.Policy` (eval mode, no gradients)."""
    spec = policy.spec
    cls = ExportedQ if policy.kind == "q" else ExportedActor
    mod = cls(policy.net, spec.centre, spec.scale).eval()
    for p in mod.parameters():
        p.requires_grad_(False)
    return mod


def raw_features(features: list[str], steps, k: int, soc: float) -> np.ndarray:
    """The raw (SI) features of step k of `steps` at `soc`, as the training environment defines them."""
    n = steps.n
    values = {"speed": steps.vbar_mps[k], "accel": steps.accel_mps2[k], "soc": soc, "p_demand": steps.p_demand_w[k],
              "time_frac": k / n, "speed_next": steps.v1_mps[k]}
    try:
        return np.array([values[f] for f in features], dtype=np.float64)
    except KeyError as exc:
        raise HevError(f"export: feature {exc} has no raw definition (have: {', '.join(values)})") from exc


def probe_features(features: list[str], n: int = 512, seed: int = 0) -> np.ndarray:
    """Plausible raw feature rows covering what a vehicle sees (urban to motorway, SoC window)."""
    rng = np.random.default_rng(seed)
    ranges = {"speed": (0.0, 35.0), "accel": (-3.0, 3.0), "soc": (0.3, 0.8), "p_demand": (-30e3, 50e3),
              "time_frac": (0.0, 1.0), "speed_next": (0.0, 35.0)}
    return np.stack([rng.uniform(*ranges[f], size=n) for f in features], axis=1)


@contextlib.contextmanager
def _quiet():
    """PyTorch's exporters warn (TorchScript is deprecated upstream) and log progress: keep the
    user's console to our own lines."""
    loggers = [logging.getLogger(n) for n in ("torch.onnx", "torch.export", "torch._dynamo", "onnxscript")]
    levels = [lg.level for lg in loggers]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for lg in loggers:
            lg.setLevel(logging.ERROR)
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                yield
        finally:
            for lg, lv in zip(loggers, levels, strict=True):
                lg.setLevel(lv)


def to_torchscript(mod: nn.Module, path: Path) -> Path:
    """Scripted and frozen (weights inlined as constants, graph simplified: ~2x faster per call)."""
    with _quiet():
        scripted = torch.jit.freeze(torch.jit.script(mod.eval()))
        tmp = path.with_name(f".{path.name}.tmp")
        torch.jit.save(scripted, str(tmp))
    tmp.replace(path)
    return path


def load_torchscript(path: Path):
    with _quiet():
        return torch.jit.load(str(path))


def to_export_program(mod: nn.Module, n_features: int, path: Path) -> Path:
    x = torch.zeros(2, n_features)
    with _quiet():
        prog = torch.export.export(mod, (x,), dynamic_shapes=({0: torch.export.Dim("batch", min=1)},))
        tmp = path.with_name(f".{path.name}.tmp")
        torch.export.save(prog, str(tmp))
    tmp.replace(path)
    return path


def load_export_program(path: Path):
    with _quiet():
        return torch.export.load(str(path)).module()


def onnx_available() -> bool:
    try:
        import onnx  # noqa: F401
        import onnxscript  # noqa: F401
    except ImportError:
        return False
    return True


def to_onnx(mod: nn.Module, n_features: int, path: Path, output_name: str = "engine_power_w") -> Path:
    x = torch.zeros(2, n_features)
    tmp = path.with_name(f".{path.name}.tmp.onnx")
    with _quiet():
        torch.onnx.export(mod, (x,), str(tmp), input_names=["features"], output_names=[output_name],
                          dynamic_shapes=({0: torch.export.Dim("batch", min=1)},), verbose=False,
                          external_data=False)
    tmp.replace(path)
    return path


def onnx_reference_run(path: Path, x: np.ndarray) -> np.ndarray:
    """Evaluate the ONNX file with onnx's own reference evaluator (no runtime needed)."""
    from onnx.reference import ReferenceEvaluator

    return np.asarray(ReferenceEvaluator(str(path)).run(None, {"features": x.astype(np.float32)})[0])


def eager_w(mod: nn.Module, x: np.ndarray) -> np.ndarray:
    with torch.no_grad():
        return mod(torch.as_tensor(x, dtype=torch.float32)).double().numpy()


def _output(policy) -> dict:
    """The exported graph's output: the engine power, or (env.action=equivalence) the equivalence
    action, whose engine power the vehicle's controller computes with the model (not in the graph)."""
    if not policy.equivalence:
        return {"name": "engine_power_w", "shape": ["batch"], "unit": "W",
                "meaning": "requested engine power; <= 0 is engine off; project to feasibility in the vehicle"}
    a = policy.action
    return {"name": "equivalence_action", "shape": ["batch"], "unit": "1",
            "meaning": "a in [-1, 1]: lambda = lambda0_g_per_soc * (1 + span * a) g of fuel per unit SoC; the engine "
                       "power is the grid power (grid_step_w) minimising fuel_g - lambda * dSoC among those feasible "
                       "at the actual SoC (hevems_cli.model.equivalence_factor.ecms_engine_power): the vehicle model is "
                       "needed at run time and is not in this graph",
            "lambda0_g_per_soc": a["lambda0_g_per_soc"], "span": a["span"], "grid_step_w": a["grid_step_w"]}


def export_policy(policy, out_dir: Path, source: str = "", onnx: bool = True) -> dict:
    """Write every format, check each against the eager module on a probe set; the manifest."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    feats = list(policy.spec.features)
    mod = exported_module(policy)
    x = probe_features(feats).astype(np.float32)
    ref = eager_w(mod, x)
    # the eager policy's observation path: normalisation in numpy (float64), then its network
    obs = (x.astype(np.float64) - policy.spec.centre) / policy.spec.scale
    with torch.no_grad():
        pol = policy.net.env_action(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
    files: dict[str, dict] = {}
    output = _output(policy)
    # the agreement tolerance in the output's own unit (W, or the dimensionless equivalence action)
    atol = AGREE_ATOL_W if output["unit"] == "W" else AGREE_ATOL_W / 57000.0

    def check(name: str, path: Path, y: np.ndarray) -> None:
        diff = float(np.max(np.abs(y - ref)))
        files[name] = {"file": path.name, "sha256": sha256_file(path), "max_abs_diff_w": diff}
        if policy.kind == "q":  # a level index may flip only where two Q values tie within float error
            ok = np.mean(np.abs(y - ref) > atol) <= 0.002
        else:
            ok = diff <= atol
        if not ok:
            raise HevError(f"export: {name} disagrees with the eager policy by up to {diff:.3g} W")

    ts = to_torchscript(mod, out_dir / "policy.torchscript.pt")
    check("torchscript", ts, eager_w(load_torchscript(ts), x))
    pt2 = to_export_program(mod, len(feats), out_dir / "policy.pt2")
    check("torch_export", pt2, eager_w(load_export_program(pt2), x))
    if onnx and onnx_available():
        ox = to_onnx(mod, len(feats), out_dir / "policy.onnx", output["name"])
        check("onnx", ox, onnx_reference_run(ox, x).astype(np.float64))
    manifest = {
        "source": source or policy.source,
        "agent": policy.agent,
        "kind": policy.kind,
        "input": {"name": "features", "shape": ["batch", len(feats)], "dtype": "float32",
                  "features": feats, "units": [FEATURE_UNITS.get(f, "?") for f in feats],
                  "normalisation": "(raw - centre) / scale, inside the graph",
                  "centre": [float(c) for c in policy.spec.centre], "scale": [float(s) for s in policy.spec.scale]},
        "output": output,
        "eager_vs_module_max_abs_diff_w": float(np.max(np.abs(pol - ref))),
        "probe_rows": int(len(x)),
        "files": files,
    }
    write_json_atomic(out_dir / "export.json", manifest)
    return manifest


def main(run_id: str, out: str | None = None) -> None:
    """`hev export RUN_ID [--out DIR]`: RUN_ID an MLflow train run id or a policy folder (resolved by
    `load_policy` through `hevems_cli.tracking.resolve_run`)."""
    try:
        policy = load_policy(run_id)
        name = Path(run_id).name if Path(run_id).exists() else run_id
        out_dir = Path(out) if out else Path("exports") / name
        m = export_policy(policy, out_dir, source=str(run_id))
    except HevError as exc:
        print(f"hev export: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from exc
    out, unit = m["output"]["name"], m["output"]["unit"]
    print(f"hev export: {m['agent']} ({m['kind']}) from {run_id}: inputs {', '.join(m['input']['features'])} "
          f"[{', '.join(m['input']['units'])}] -> {out} [{unit}]")
    if unit != "W":
        print("  the output is the equivalence action: its engine power needs the vehicle model (export.json, output)")
    for name, f in m["files"].items():
        print(f"  {name:<12} {out_dir / f['file']}  max |exported - eager| = {f['max_abs_diff_w']:.2e} {unit}")
    if "onnx" not in m["files"]:
        print("  onnx         skipped: install the export extra (onnx, onnxscript) for ONNX")
    print(f"hev export: wrote {out_dir / 'export.json'}")
