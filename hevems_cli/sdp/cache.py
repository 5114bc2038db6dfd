"""A content-addressed store of SDP solutions (as `dp.cache` for DP).

Key: sha256 of the model hash, the trips' content hashes (in order), the driver grid and
smoothing, the SDP grids, key-off cost and stopping rule, the problem's cost, and the bytes of the
source files that decide the result (this package, `hevems_cli/dp`, `hevems_cli/model`). One
folder per key under `cache_dir` (default `.hev_cache/sdp`): the driver model's artefact,
`solution.npz` (J, EJ, policy_w, grids) and `result.json`, written under a temporary name and
renamed into place; a damaged entry is recomputed.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np

from hevems_cli.dp.problem import Grid
from hevems_cli.errors import HevError
from hevems_cli.io import write_json_atomic
from hevems_cli.model.build import build_powertrain, model_hash
from hevems_cli.paths import CONF_DIR
from hevems_cli.sdp import driver_model as dm
from hevems_cli.sdp.problem import make_keyoff
from hevems_cli.sdp.solver import SDPResult, solve

FORMAT = 1
_HERE = Path(__file__).parent
_SOURCE_DIRS = (_HERE, _HERE.parent / "dp", _HERE.parent / "model")
_ARRAYS = ("J", "EJ", "policy_w", "p_end")
_SCALARS = [f.name for f in fields(SDPResult) if f.name not in (*_ARRAYS, "grid", "keyoff", "history")]


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    h = hashlib.sha256()
    for path in sorted(p for d in _SOURCE_DIRS for p in d.glob("*.py")):
        h.update(str(path.relative_to(_HERE.parent)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def driver_grid(driver_cfg) -> dm.StateGrid:
    return dm.StateGrid.from_config(driver_cfg)


def cache_key(vehicle_cfg, cycles, problem, driver_cfg, sdp_cfg) -> str:
    keep = ("soc_min", "soc_max", "soc_step", "pe_step_w", "pe_max_w", "unservable_g", "tol_g", "max_iterations")
    content = {
        "format": FORMAT, "code": code_hash(), "model": model_hash(vehicle_cfg),
        "trips": [[c.name, c.content_hash()] for c in cycles],
        "driver": {**driver_grid(driver_cfg).__dict__, "alpha": float(driver_cfg.alpha)},
        "sdp": {k: getattr(sdp_cfg, k) for k in keep},
        "keyoff": asdict(make_keyoff(sdp_cfg, problem)),
        "cost": {k: float(getattr(problem, k)) for k in ("soc_initial", "soc_ref", "delta")},
    }
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:32]


def _store(folder: Path, model: dm.DriverModel, res: SDPResult) -> None:
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", dir=folder.parent))
    os.chmod(tmp, 0o755)
    try:
        dm.save(model, tmp)
        np.savez(tmp / "solution.npz", **{k: getattr(res, k) for k in _ARRAYS}, soc=res.grid.soc, pe_w=res.grid.pe_w)
        write_json_atomic(tmp / "result.json", {k: getattr(res, k) for k in _SCALARS})
        try:
            os.rename(tmp, folder)
        except OSError:  # written meanwhile by another process
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _load(folder: Path, keyoff) -> tuple[dm.DriverModel, SDPResult] | None:
    try:
        model = dm.load(folder)
        arr = np.load(folder / "solution.npz")
        meta = json.loads((folder / "result.json").read_text())
        soc = arr["soc"]
        grid = Grid(soc=soc, soc0=float(soc[0]), dsoc=float(soc[1] - soc[0]), pe_w=arr["pe_w"])
        res = SDPResult(**{k: arr[k] for k in _ARRAYS}, grid=grid, keyoff=keyoff,
                        **{k: meta[k] for k in _SCALARS})
    except Exception:  # noqa: BLE001  (missing or damaged entry: recompute it)
        return None
    return model, res


def solve_cached(vehicle_cfg, cycles, problem, driver_cfg, sdp_cfg, *, use_cache: bool = True,
                 progress: bool | None = None) -> tuple[dm.DriverModel, SDPResult, bool, str]:
    """(driver model, SDP solution, cache hit, key): estimate the chain from `cycles` and solve it,
    or read both from the cache."""
    key = cache_key(vehicle_cfg, cycles, problem, driver_cfg, sdp_cfg)
    folder = Path(sdp_cfg.cache_dir) / key
    keyoff = make_keyoff(sdp_cfg, problem)
    if use_cache and folder.is_dir():
        hit = _load(folder, keyoff)
        if hit is not None:
            return (*hit, True, key)
        shutil.rmtree(folder, ignore_errors=True)
    pt = build_powertrain(vehicle_cfg)
    model = dm.estimate(cycles, driver_grid(driver_cfg), alpha=float(driver_cfg.alpha), pt=pt)
    res = solve(pt, model, problem, sdp_cfg, progress=progress)
    if use_cache:
        _store(folder, model, res)
    return model, res, False, key


def training_trips(driver_cfg) -> list[str]:
    """`driver.trips`, else the `train` list of conf/split/`driver.split`.yaml."""
    if driver_cfg.trips:
        return [str(t) for t in driver_cfg.trips]
    if not driver_cfg.split:
        raise HevError("driver.trips: empty and no driver.split given: name the trips the chain is estimated from")
    path = CONF_DIR / "split" / f"{driver_cfg.split}.yaml"
    if not path.is_file():
        raise HevError(f"driver.split: no split '{driver_cfg.split}' ({path} not found)")
    from omegaconf import OmegaConf

    return [str(t) for t in OmegaConf.load(path).train]


def configured_solution(vehicle_cfg, problem, driver_cfg, sdp_cfg) -> tuple[dm.DriverModel, SDPResult, bool, str]:
    """`solve_cached` on the trips the config names (what `hev sdp` and controller=sdp use)."""
    from hevems_cli.cycles import resolve_cycle

    cycles = [resolve_cycle(t, driver_cfg.catalog_dir) for t in training_trips(driver_cfg)]
    return solve_cached(vehicle_cfg, cycles, problem, driver_cfg, sdp_cfg, use_cache=bool(sdp_cfg.cache))
