"""`hev export`: the exported networks (raw SI features in, engine power W out) agree with the eager
policy that evaluation runs (`Policy.engine_power_w`, which builds its observation with the
training environment's kernel)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from hevems_cli import export
from hevems_cli.agents.networks import Actor, QNetwork
from hevems_cli.agents.policy import Policy
from hevems_cli.configs.common import VehicleConfig
from hevems_cli.configs.train import EnvConfig
from hevems_cli.cycles import Cycle
from hevems_cli.env.core import obs_spec
from hevems_cli.model.api import prepare_steps
from hevems_cli.model.build import build_powertrain

FEATURES = ["speed", "accel", "soc", "p_demand", "time_frac", "speed_next"]


def make_policy(kind: str, seed: int = 0) -> Policy:
    torch.manual_seed(seed)
    env = EnvConfig(features=FEATURES)
    spec = obs_spec(env, 0.6)
    meta = {"agent": "dql" if kind == "q" else "ddpg", "kind": kind, "hidden": [32, 32], "obs_dim": spec.dim,
            "observation": spec.to_dict()}
    if kind in ("actor", "actor-sliver"):
        # an off band below 0 and a gap up to 5 kW (the train stage's ActionMap), or the powers
        # below 5 kW on a sliver (wide here, so that many outputs land on it)
        share = 0.3 if kind == "actor-sliver" else 0.0
        meta.update({"kind": "actor", "action_low_w": -6000.0, "action_high_w": 57000.0, "p_on_min_w": 5000.0,
                     "low_power_share": share})
        net = Actor(spec.dim, [32, 32], -6000.0, 57000.0, 5000.0, share)
        if share:  # outputs around the sliver's middle and spread over it (all 116 test points land on it)
            u_mid = float(net.u_on + net.u_low) / 2.0
            with torch.no_grad():
                net.net[-1].weight.mul_(3.0)
                net.net[-1].bias.fill_(float(np.arctanh(u_mid * net.tanh_at_saturation)))
    else:
        levels = np.linspace(0.0, 57000.0, 12)
        meta["levels_w"] = [float(x) for x in levels]
        net = QNetwork(spec.dim, [32, 32], levels)
    return Policy(net, meta, "test")


@pytest.fixture(scope="module")
def steps():
    pt = build_powertrain(VehicleConfig())
    c = Cycle.standard("nycc")
    return prepare_steps(pt, Cycle("nycc200", c.time_s[:200], c.speed_mps[:200]))


@pytest.mark.parametrize("kind", ["actor", "actor-sliver", "q"])
def test_exported_formats_agree_with_the_eager_policy(kind, steps, tmp_path):
    policy = make_policy(kind)
    manifest = export.export_policy(policy, tmp_path, source="test")
    assert manifest["input"]["features"] == FEATURES and manifest["output"]["unit"] == "W"
    assert json.loads((tmp_path / "export.json").read_text())["files"].keys() == manifest["files"].keys()
    expected = {"torchscript", "torch_export"} | ({"onnx"} if export.onnx_available() else set())
    assert set(manifest["files"]) == expected

    ts = export.load_torchscript(tmp_path / "policy.torchscript.pt")
    prog = export.load_export_program(tmp_path / "policy.pt2")
    ks = list(range(0, steps.n, 7))
    socs = [0.45, 0.58, 0.6, 0.66]
    x = np.array([export.raw_features(FEATURES, steps, k, s) for k in ks for s in socs], dtype=np.float32)
    eager = np.array([policy.engine_power_w(steps, k, s) for k in ks for s in socs])
    for mod in (ts, prog):
        y = export.eager_w(mod, x)
        if kind != "q":
            assert np.max(np.abs(y - eager)) <= export.AGREE_ATOL_W
        else:  # greedy levels: identical except at float-level ties
            assert np.mean(np.abs(y - eager) <= export.AGREE_ATOL_W) >= 0.99
    if export.onnx_available():
        y = export.onnx_reference_run(tmp_path / "policy.onnx", x)
        assert np.max(np.abs(y - export.eager_w(ts, x))) <= export.AGREE_ATOL_W
    # the network is not constant: the comparison above means something
    assert np.ptp(eager) > 1000.0


def test_raw_features_are_the_environment_observation_before_normalisation(steps):
    policy = make_policy("actor")
    for k, soc in ((0, 0.6), (57, 0.52), (steps.n - 1, 0.7)):
        obs = policy.observation(steps, k, soc)
        raw = export.raw_features(FEATURES, steps, k, soc)
        assert np.allclose((raw - policy.spec.centre) / policy.spec.scale, obs)


def test_export_cli_reads_a_policy_folder_and_rejects_a_bad_one(steps, tmp_path, workdir, capsys):
    """(workdir: the stage tracks to MLflow, so its store must not be the checkout's mlflow.db.)"""
    from hevems_cli.agents.policy import save_policy
    from hevems_cli.env.core import ObsSpec

    policy = make_policy("actor")

    class Agent:  # what save_policy needs from an agent: its network and action mapping
        def policy_network(self):
            return policy.net

        def policy_meta(self):
            return {"kind": "actor", "action_low_w": -6000.0, "action_high_w": 57000.0, "p_on_min_w": 5000.0}

    spec = ObsSpec.from_dict(policy.meta["observation"])
    save_policy(tmp_path / "run" / "policy", Agent(), "ddpg", [32, 32], spec, {})
    export.main(str(tmp_path / "run"), str(tmp_path / "out"))
    out = capsys.readouterr().out
    assert "torchscript" in out and (tmp_path / "out" / "policy.torchscript.pt").stat().st_size > 0
    with pytest.raises(SystemExit) as exc:
        export.main(str(tmp_path / "nothing-here"), str(tmp_path / "out2"))
    assert exc.value.code == 2
    assert "hev export: error:" in capsys.readouterr().err
