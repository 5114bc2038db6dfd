"""Drive cycles: a `Cycle` type (units in every field), the shipped standard cycles, and the one
resolver of "a cycle by name" (`resolve_cycle`) that every command and stage uses.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hevems_cli import catalog
from hevems_cli.errors import InputError
from hevems_cli.numcsv import read_numeric_csv
from hevems_cli.paths import DATA_DIR, resolve_input

STANDARD_DIR = DATA_DIR / "cycles" / "standard"
MPH = 0.44704


@dataclass
class Cycle:
    """A speed trace sampled at `time_s`; acceleration and distance are derived."""

    name: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    source: str = ""
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        # contiguous and writable (a copy only where they are not, e.g. Parquet's read-only
        # buffers): numba compiles a kernel once per array layout and flag, so one kind for all
        self.time_s = np.require(self.time_s, dtype=float, requirements="CW")
        self.speed_mps = np.require(self.speed_mps, dtype=float, requirements="CW")
        where = self.source or self.name
        if self.time_s.shape != self.speed_mps.shape or self.time_s.ndim != 1:
            raise InputError(f"{where}: time_s and speed_mps must be 1-D arrays of the same length")
        if len(self.time_s) < 2:
            raise InputError(f"{where}: a cycle needs at least 2 samples, got {len(self.time_s)}")
        if not np.all(np.isfinite(self.speed_mps)):
            i = int(np.flatnonzero(~np.isfinite(self.speed_mps))[0])
            raise InputError(f"{where}: speed_mps is not finite at row {i} (t={self.time_s[i]} s)")
        if np.any(np.diff(self.time_s) <= 0):
            i = int(np.flatnonzero(np.diff(self.time_s) <= 0)[0]) + 1
            raise InputError(f"{where}: time_s does not increase at row {i} (t={self.time_s[i]} s)")
        if np.any(self.speed_mps < 0):
            i = int(np.flatnonzero(self.speed_mps < 0)[0])
            raise InputError(f"{where}: speed_mps is negative at row {i}: {self.speed_mps[i]}")

    # derived ------------------------------------------------------------------------------
    @property
    def dt_s(self) -> np.ndarray:
        return np.diff(self.time_s)

    @property
    def accel_mps2(self) -> np.ndarray:
        """Per step (n - 1 values): (v[k+1] - v[k]) / dt."""
        return np.diff(self.speed_mps) / self.dt_s

    @property
    def distance_m(self) -> np.ndarray:
        """Cumulative distance at each sample (trapezoidal; at 1 Hz equal to the model's v-bar sum)."""
        seg = 0.5 * (self.speed_mps[1:] + self.speed_mps[:-1]) * self.dt_s
        return np.concatenate([[0.0], np.cumsum(seg)])

    @property
    def distance_km(self) -> float:
        return float(self.distance_m[-1] / 1000.0)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    @property
    def max_speed_kmh(self) -> float:
        return float(self.speed_mps.max() * 3.6)

    @property
    def steps(self) -> int:
        return len(self.time_s) - 1

    def content_hash(self) -> str:
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.time_s).tobytes())
        h.update(np.ascontiguousarray(self.speed_mps).tobytes())
        return h.hexdigest()[:16]

    def info(self) -> dict:
        return {
            "name": self.name,
            "samples": len(self.time_s),
            "duration_s": self.duration_s,
            "distance_km": round(self.distance_km, 3),
            "max_speed_kmh": round(self.max_speed_kmh, 1),
        }

    # loading ------------------------------------------------------------------------------
    @classmethod
    def from_file(cls, path: str | Path, name: str | None = None) -> Cycle:
        """CSV or Parquet with `time_s` and one of `speed_mps`, `speed_kmh`, `speed_mph`."""
        p = resolve_input(path)
        if not p.exists():
            raise InputError(f"{path}: no such cycle file")
        try:
            df = _read_table(p)  # a DataFrame, or a dict of columns for a plain numeric CSV
        except Exception as exc:  # any reader failure is a bad file, reported in one line
            raise InputError(f"{p}: cannot read as a cycle ({type(exc).__name__}: {exc})") from exc
        columns = list(df)
        if "time_s" not in columns:
            raise InputError(f"{p}: missing column 'time_s' (has {columns[:6]})")
        if "speed_mps" in columns:
            v = np.asarray(df["speed_mps"], dtype=float)
        elif "speed_kmh" in columns:
            v = np.asarray(df["speed_kmh"], dtype=float) / 3.6
        elif "speed_mph" in columns:
            v = np.asarray(df["speed_mph"], dtype=float) * MPH
        else:
            raise InputError(f"{p}: missing a speed column (speed_mps, speed_kmh or speed_mph)")
        meta = catalog.read_metadata(p) if p.suffix == ".parquet" else {}
        return cls(name or p.stem, np.asarray(df["time_s"], dtype=float), v, source=str(p), metadata=meta)

    @classmethod
    def standard(cls, name: str) -> Cycle:
        path = STANDARD_DIR / f"{name}.csv"
        if not path.exists():
            raise InputError(f"cycle '{name}': not a shipped standard cycle (have: {', '.join(standard_names())})")
        return cls.from_file(path, name)


def _read_table(p: Path):
    """A plain numeric CSV (every shipped cycle) as {column: array} without pandas (its import is
    ~0.3 s CPU of a ~1.5 s `hev dp`: hevems_cli/numcsv.py); Parquet and any other CSV through pandas."""
    if p.suffix != ".parquet":
        plain = read_numeric_csv(p, comment="#")
        if plain is not None:
            header, data = plain
            return {name: np.ascontiguousarray(data[:, i]) for i, name in enumerate(header)}
    import pandas as pd  # lazy: see above

    return pd.read_parquet(p) if p.suffix == ".parquet" else pd.read_csv(p, comment="#")


def standard_names() -> list[str]:
    return sorted(p.stem for p in STANDARD_DIR.glob("*.csv"))


def load_trip(catalog_dir: str | Path, trip_id: str) -> Cycle:
    """An ingested trip as a Cycle; `metadata` holds the trip's provenance and figures."""
    path = catalog.find_trip(catalog_dir, trip_id)
    df = catalog.read_trip_file(path, columns=["time_s", "speed_mps"])
    meta = catalog.read_metadata(path)
    meta["catalog_dir"] = str(path.parent.parent)
    return Cycle(str(trip_id), df["time_s"].to_numpy(float), df["speed_mps"].to_numpy(float),
                 source=str(path), metadata=meta)


def _in_catalog(catalog_dir: str | Path, name: str) -> bool:
    root = resolve_input(catalog_dir)
    try:
        return catalog.trip_path(root, name).exists()
    except InputError:  # not a plain name: cannot be a trip id
        return False


def resolve_cycle(name_or_path: str, catalog_dir: str | Path = "data/catalog") -> Cycle:
    """A cycle by name, tried in this order:

    1. a shipped standard cycle (`udds`, `wltc_class3b`, ...);
    2. a named trip (`conf/cycle/NAME.yaml` of kind catalog: `cycle1`, `cycle2`), from `catalog_dir`;
    3. a trip id in `catalog_dir`;
    4. a CSV/Parquet file (`Cycle.from_file`).
    """
    name = str(name_or_path)
    if name in standard_names():
        return Cycle.standard(name)
    named = catalog.named_trips()
    if name in named:
        cyc = load_trip(catalog_dir, named[name]["trip_id"])
        cyc.name = name
        return cyc
    if _in_catalog(catalog_dir, name):
        return load_trip(catalog_dir, name)
    if resolve_input(name).is_file():
        return Cycle.from_file(name)
    trips = f"a trip id in {catalog_dir}, " if (resolve_input(catalog_dir) / catalog.CATALOG).exists() else ""
    raise InputError(f"cycle '{name}': not a standard cycle ({', '.join(standard_names())}), a named trip "
                     f"({', '.join(named) or 'none'}), {trips}or a cycle file")


def load_cycle(cfg) -> Cycle:
    """The cycle a `CycleConfig` names (standard, ingested catalog trip, or any file)."""
    kind = cfg.kind
    if kind == "standard":
        return Cycle.from_file(cfg.path, cfg.name) if cfg.path else Cycle.standard(cfg.name)
    if kind == "file":
        if not cfg.path:
            raise InputError("cycle.path: required when cycle.kind=file")
        return Cycle.from_file(cfg.path, cfg.name)
    if kind == "catalog":
        if not cfg.trip_id:
            raise InputError("cycle.trip_id: required when cycle.kind=catalog")
        cyc = load_trip(cfg.catalog_dir, cfg.trip_id)
        if cfg.name and cfg.name != "catalog":
            cyc.name = cfg.name
        return cyc
    raise InputError(f"cycle.kind: '{kind}' is not one of standard, catalog, file")


def shipped_summary() -> dict:
    return json.loads((STANDARD_DIR / "summary.json").read_text())
