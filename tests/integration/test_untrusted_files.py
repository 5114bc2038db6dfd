"""Files hev reads back run no code (issue 29, item 1): a pickle whose `__reduce__` would create a
marker folder is planted in a checkpoint, a policy's weights and the DP / SDP caches; reading them
fails in one line naming the file (checkpoint, policy) or recomputes (cache), and the marker never
appears."""

from __future__ import annotations

import json
import os
import pickle
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch

from hevems_cli.agents import load_policy
from hevems_cli.agents.safe_load import load_torch
from hevems_cli.bench import short_cycle_csv
from hevems_cli.errors import HevError


class Payload:
    """Unpickling it calls `os.mkdir(marker)`: the marker appears iff the reader ran the pickle's code."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


def _hev(*args, cwd: Path, timeout: int = 300) -> subprocess.CompletedProcess:
    """In this process (tests/inprocess.py): a payload that ran would make its marker here as well.
    `timeout` is a subprocess's only."""
    from tests.inprocess import run_hev

    return run_hev(*args, cwd=cwd, env={**os.environ, "MLFLOW_TRACKING_URI": f"sqlite:///{cwd / 'mlflow.db'}"})


def _one_error_line(res, stage: str) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith(f"hev {stage}: error:"), lines[0]
    return lines[0]


def test_the_payload_runs_when_unpickled_unsafely(tmp_path):
    """The probe itself: a plain unpickle of the planted file does create the marker."""
    marker = tmp_path / "marker"
    torch.save({"format": 2, "x": Payload(marker)}, tmp_path / "p.pt")
    torch.load(tmp_path / "p.pt", weights_only=False)
    assert marker.exists()


def test_resume_from_a_crafted_checkpoint_runs_nothing_and_is_one_line(tmp_path):
    marker = tmp_path / "marker"
    ckpt = tmp_path / "crafted" / "checkpoints" / "last.pt"
    ckpt.parent.mkdir(parents=True)
    torch.save({"format": 2, "config": {}, "agent": Payload(marker)}, ckpt)
    res = _hev("train", "experiment=smoke", "cycle=file", f"cycle.path={short_cycle_csv(tmp_path)}", "cycle.name=short",
               "tracking.enabled=false", "train.plots=false", f"resume={tmp_path / 'crafted'}",
               f"hydra.run.dir={tmp_path / 'run'}", cwd=tmp_path)
    assert not marker.exists()
    assert res.returncode == 2
    line = _one_error_line(res, "train")
    assert str(ckpt) in line and "refused" in line


def test_a_crafted_policy_runs_nothing_and_is_one_line(tmp_path):
    marker = tmp_path / "marker"
    d = tmp_path / "run" / "policy"
    d.mkdir(parents=True)
    (d / "policy.json").write_text(json.dumps({"format": 1, "kind": "q", "obs_dim": 6, "hidden": [4],
                                               "levels_w": [0.0, 1000.0], "agent": "dql"}))
    torch.save({"w": Payload(marker)}, d / "actor.pt")
    with pytest.raises(HevError, match="actor.pt: not a policy's weights hev can read") as err:
        load_policy(tmp_path / "run")
    assert "\n" not in str(err.value)
    res = _hev("export", str(tmp_path / "run"), "--out", str(tmp_path / "exp"), cwd=tmp_path)
    assert not marker.exists()
    assert res.returncode == 2 and str(d / "actor.pt") in _one_error_line(res, "export")


def test_the_safe_loader_reads_what_a_checkpoint_holds(tmp_path):
    """Tensors, NumPy arrays of every dtype a replay keeps, NumPy scalars, RNG states, plain values."""
    content = {"t": torch.arange(3.0), "a": {k: np.arange(4).astype(k) for k in ("f8", "f4", "i8", "i4", "u1", "?")},
               "rng": np.random.default_rng(0).bit_generator.state, "s": np.float64(2.5), "n": None, "l": [1, "x"]}
    torch.save(content, tmp_path / "c.pt")
    back = load_torch(tmp_path / "c.pt", "checkpoint")
    assert torch.equal(back["t"], content["t"]) and back["s"] == 2.5 and back["l"] == [1, "x"]
    assert all(np.array_equal(back["a"][k], v) and back["a"][k].dtype == v.dtype for k, v in content["a"].items())
    assert back["rng"] == content["rng"]


def _plant_npz(path: Path, marker: Path, pickled_file: bool) -> None:
    """An .npz whose array is an object array of the payload, or a bare pickle under the .npz name."""
    if pickled_file:
        path.write_bytes(pickle.dumps(Payload(marker)))
    else:
        with open(path, "wb") as fh:
            np.savez(fh, pe_w=np.array([Payload(marker)], dtype=object), soc=np.array([Payload(marker)], dtype=object))


@pytest.mark.parametrize("pickled_file", [False, True])
def test_a_crafted_dp_cache_entry_runs_nothing_and_is_recomputed(tmp_path, pickled_file):
    from hevems_cli.dp import cache as dp_cache

    marker = tmp_path / "marker"
    folder = tmp_path / "entry"
    folder.mkdir()
    (folder / "result.json").write_text(json.dumps({"fuel_g": 1.0}))
    _plant_npz(folder / "arrays.npz", marker, pickled_file)
    assert dp_cache._load(folder, "k") is None  # a damaged entry: the caller recomputes it
    assert not marker.exists()


@pytest.mark.parametrize("pickled_file", [False, True])
def test_a_crafted_sdp_cache_entry_runs_nothing_and_is_recomputed(tmp_path, pickled_file):
    from hevems_cli.sdp import cache as sdp_cache
    from hevems_cli.sdp import driver_model as dm

    marker = tmp_path / "marker"
    folder = tmp_path / "entry"
    folder.mkdir()
    (folder / dm.ARTEFACT_JSON).write_text(json.dumps({"format": dm.FORMAT, "grid": {}, "alpha": 0.5, "dt_s": 1.0,
                                                       "trips": []}))
    _plant_npz(folder / dm.ARTEFACT_NPZ, marker, pickled_file)
    _plant_npz(folder / "solution.npz", marker, pickled_file)
    (folder / "result.json").write_text("{}")
    assert sdp_cache._load(folder, None) is None
    with pytest.raises(HevError, match="cannot read the driver model"):
        dm.load(folder)
    assert not marker.exists()


# --- hev server ---------------------------------------------------------------------------------

def test_hev_server_listens_on_localhost_unless_told_and_warns_when_opened(monkeypatch):
    from typer.testing import CliRunner

    from hevems_cli import server as server_lib
    from hevems_cli.cli import app

    seen = []
    monkeypatch.setattr(server_lib, "serve", lambda port, store, dest, host: seen.append(host) or 0)
    assert CliRunner().invoke(app, ["server"]).exit_code == 0
    assert seen == ["127.0.0.1"]
    assert server_lib.server_command(5000, "sqlite:///x.db", Path("a"))[4:6] == ["--host", "127.0.0.1"]
    for host in ("127.0.0.1", "localhost", "::1"):
        assert server_lib.exposure_warning(host) is None
    warning = server_lib.exposure_warning("0.0.0.0")
    assert "no authentication" in warning and "0.0.0.0" in warning and "\n" not in warning
