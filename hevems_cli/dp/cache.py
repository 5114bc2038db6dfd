"""A content-addressed store of DP solutions, so `hev train` reuses expert trajectories.

Key: sha256 of (model hash, cycle content hash, grid, cost, terminal condition, and the bytes of
the source files that decide the result: this package and the model). One folder per key under
`cache_dir` (default `.hev_cache/dp` in the working directory): `trajectory.parquet`,
`arrays.npz` (pe_w, soc), `result.json` (figures and timings). A folder is written under a
temporary name and renamed into place, so a reader never sees half a solution.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import asdict, fields, is_dataclass
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf
from pyarrow.lib import ArrowException

from hevems_cli.cycles import Cycle, load_cycle
from hevems_cli.dp.problem import make_terminal
from hevems_cli.dp.solver import DPResult, solve
from hevems_cli.io import write_json_atomic, write_parquet_atomic
from hevems_cli.model.api import prepare_steps
from hevems_cli.model.build import build_powertrain, model_hash

CACHE_FORMAT = 1
_SOURCE_DIRS = (Path(__file__).parent, Path(__file__).parent.parent / "model")
GRID_FIELDS = ("soc_min", "soc_max", "soc_step", "pe_step_w", "pe_max_w")
COST_FIELDS = ("soc_initial", "soc_ref", "delta", "trace_miss")
# the DPResult fields stored in result.json (everything but the arrays and the trajectory)
_SCALARS = [f.name for f in fields(DPResult) if f.name not in ("columns", "pe_w", "soc", "value", "knots")]


def _as_dict(obj) -> dict:
    if is_dataclass(obj):
        return asdict(obj)
    return dict(OmegaConf.to_container(obj, resolve=True))


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """Hash of the source files a DP result depends on (this package and the model), once per process."""
    h = hashlib.sha256()
    for path in sorted(p for d in _SOURCE_DIRS for p in d.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_key(vehicle_cfg, cycle: Cycle, problem, dp_cfg) -> str:
    """Content hash of everything that determines a DP solution."""
    dp = _as_dict(dp_cfg)
    prob = _as_dict(problem)
    term = make_terminal(dp_cfg, problem)
    content = {
        "format": CACHE_FORMAT,
        "code": code_hash(),
        "model": model_hash(vehicle_cfg),
        "fuel_density_kgpl": float(vehicle_cfg.fuel_density_kgpl),
        "cycle": cycle.content_hash(),
        "grid": {k: dp[k] for k in GRID_FIELDS},
        "cost": {k: prob[k] for k in COST_FIELDS},
        "terminal": asdict(term),
    }
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:32]


def _load(folder: Path, key: str) -> DPResult | None:
    try:
        meta = json.loads((folder / "result.json").read_text())
        arrays = np.load(folder / "arrays.npz")
        columns = _read_columns(folder / "trajectory.parquet")
        result = DPResult(columns=columns, pe_w=arrays["pe_w"], soc=arrays["soc"],
                          **{k: meta[k] for k in _SCALARS if k in meta})
    except (OSError, ValueError, KeyError, TypeError, ArrowException):  # missing or damaged entry: recompute it
        return None
    result.cache_hit = True
    result.cache_key = key
    return result


def _column_array(column) -> np.ndarray:
    """An Arrow column as a numpy array from its buffers: `to_numpy()` (and `pq.read_table`)
    import pandas, ~0.3 s of CPU of a `hev dp` whose DP is a cache hit. float64, int64 and bool
    without nulls (what `_store` writes); anything else through `to_numpy()`."""
    import pyarrow as pa

    arr = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    n, off = len(arr), arr.offset
    if arr.null_count == 0 and (arr.type == pa.float64() or arr.type == pa.int64()):
        dtype = np.dtype(arr.type.to_pandas_dtype())
        return np.frombuffer(arr.buffers()[1], dtype=dtype, count=n, offset=off * dtype.itemsize).copy()
    if arr.null_count == 0 and arr.type == pa.bool_():
        bits = np.unpackbits(np.frombuffer(arr.buffers()[1], dtype=np.uint8), bitorder="little")
        return bits[off:off + n].astype(bool)
    return column.to_numpy()


def _read_columns(path: Path) -> dict[str, np.ndarray]:
    """trajectory.parquet as {column: array}, without pandas (what `DPResult.columns` holds)."""
    import pyarrow.parquet as pq

    table = pq.ParquetFile(path).read()  # pq.read_table imports pandas
    return {name: _column_array(table.column(name)) for name in table.column_names}


def _store(folder: Path, key: str, result: DPResult) -> None:
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}.", dir=folder.parent))
    os.chmod(tmp, 0o755)  # mkdtemp makes it private; the cache is shared by every stage
    try:
        write_parquet_atomic(result.columns, tmp / "trajectory.parquet", {"dp_cache_key": key})
        np.savez(tmp / "arrays.npz", pe_w=result.pe_w, soc=result.soc)
        meta = {k: getattr(result, k) for k in _SCALARS}
        meta["cache_hit"] = False
        write_json_atomic(tmp / "result.json", meta)
        try:
            os.rename(tmp, folder)
        except OSError:  # written meanwhile by another process: theirs is as good as ours
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def solve_cached(vehicle_cfg, cycle, problem, dp_cfg, cache_dir: str | Path | None = None) -> DPResult:
    """`solve` through the cache: the stored solution when the key matches, else solve and store.

    `cycle` is a `Cycle` or a `CycleConfig`; `cache_dir` None means `dp_cfg.cache_dir`
    (default `.hev_cache/dp`, relative to the working directory).
    """
    if not isinstance(cycle, Cycle):
        cycle = load_cycle(cycle)
    root = Path(cache_dir if cache_dir is not None else getattr(dp_cfg, "cache_dir", ".hev_cache/dp"))
    key = cache_key(vehicle_cfg, cycle, problem, dp_cfg)
    folder = root / key
    if folder.is_dir():
        hit = _load(folder, key)
        if hit is not None:
            return hit
        shutil.rmtree(folder, ignore_errors=True)
    pt = build_powertrain(vehicle_cfg)
    steps = prepare_steps(pt, cycle, bool(problem.trace_miss))
    result = solve(pt, steps, problem, dp_cfg, fuel_density_kgpl=float(vehicle_cfg.fuel_density_kgpl))
    result.cache_key = key
    _store(folder, key, result)
    return result
