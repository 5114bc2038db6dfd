"""The catalog of ingested trips (written by `hev ingest`): load a trip as a `Cycle`, list trips.

Layout of a catalog folder: `catalog.parquet` (one row per trip), `trips/<trip_id>.parquet`
(time_s, speed_mps, accel_mps2, distance_m and whatever optional channels the log had, e.g.
p_engine_w; provenance in the file's key-value metadata). A relative `catalog_dir` is looked up
in the working directory, else in the repository, so the shipped `data/catalog` works anywhere.
"""

from __future__ import annotations

import difflib
from pathlib import Path

import pandas as pd

from hevems_cli.cycles import Cycle
from hevems_cli.errors import InputError
from hevems_cli.paths import CONF_DIR, resolve_input

CATALOG = "catalog.parquet"


def _root(catalog_dir: str | Path) -> Path:
    root = resolve_input(catalog_dir)
    if not (root / CATALOG).exists():
        raise InputError(f"cycle.catalog_dir: {catalog_dir}: no {CATALOG} there (run `hev ingest` first)")
    return root


def read_catalog(catalog_dir: str | Path) -> pd.DataFrame:
    return pd.read_parquet(_root(catalog_dir) / CATALOG)


def _trip_path(catalog_dir: str | Path, trip_id: str) -> Path:
    root = _root(catalog_dir)
    path = root / "trips" / f"{trip_id}.parquet"
    if not path.exists():
        ids = read_catalog(catalog_dir)["trip_id"].astype(str).tolist() if (root / CATALOG).exists() else []
        near = difflib.get_close_matches(str(trip_id), ids, n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(near)}?" if near else f" ({len(ids)} trips; `hev cycles` lists them)"
        raise InputError(f"cycle.trip_id: '{trip_id}' is not a trip in {root}{hint}")
    return path


def _metadata(path: Path) -> dict:
    import pyarrow.parquet as pq

    raw = pq.read_schema(path).metadata or {}
    return {k.decode(): v.decode() for k, v in raw.items() if not k.startswith(b"pandas")}


def load_trip_frame(catalog_dir: str | Path, trip_id: str) -> pd.DataFrame:
    """Every column of a trip at 1 s, e.g. the logged `p_engine_w` that `expert=logged` uses."""
    path = _trip_path(catalog_dir, trip_id)
    df = pd.read_parquet(path)
    df.attrs.update(_metadata(path))
    return df


def load_trip(catalog_dir: str | Path, trip_id: str) -> Cycle:
    """An ingested trip as a Cycle; `metadata` holds the trip's provenance and figures."""
    path = _trip_path(catalog_dir, str(trip_id))
    df = pd.read_parquet(path, columns=["time_s", "speed_mps"])
    meta = _metadata(path)
    meta["catalog_dir"] = str(path.parent.parent)
    return Cycle(str(trip_id), df["time_s"].to_numpy(float), df["speed_mps"].to_numpy(float),
                 source=str(path), metadata=meta)


def named_trips() -> dict[str, dict]:
    """conf/cycle/*.yaml entries that name a catalog trip (cycle1, cycle2): name -> their fields."""
    from omegaconf import OmegaConf

    out = {}
    for f in sorted((CONF_DIR / "cycle").glob("*.yaml")):
        node = OmegaConf.to_container(OmegaConf.load(f))
        if isinstance(node, dict) and node.get("kind") == "catalog" and node.get("trip_id"):
            out[f.stem] = node
    return out


def resolve_named_trip(name: str, catalog_dir: str | Path = "data/catalog") -> Cycle:
    """`cycle1`/`cycle2` (conf/cycle/NAME.yaml) or a trip id, loaded from `catalog_dir`."""
    named = named_trips()
    if name in named:
        cyc = load_trip(catalog_dir, named[name]["trip_id"])
        cyc.name = name
        return cyc
    return load_trip(catalog_dir, name)


def list_trips(catalog_dir: str | Path = "data/catalog") -> list[dict]:
    """One dict per ingested trip (for `hev cycles`); empty when there is no catalog."""
    try:
        cat = read_catalog(catalog_dir)
    except InputError:
        return []
    alias = {v["trip_id"]: k for k, v in named_trips().items()}
    rows = []
    for r in cat.sort_values(["source", "trip_id"]).itertuples(index=False):
        kind = f"trip:{r.source}" + (f" ={alias[r.trip_id]}" if r.trip_id in alias else "")
        rows.append({"name": r.trip_id, "samples": int(r.samples), "duration_s": float(r.duration_s),
                     "distance_km": float(r.distance_km), "max_speed_kmh": float(r.max_speed_kmh),
                     "kind": kind})
    return rows
