"""The catalog folder of ingested trips: its on-disk layout (the one definition), and its readers.

Layout of a catalog folder (written by `hev ingest`, hevems_cli/ingest/store.py):

- `catalog.parquet`: one row per trip, the columns of `CATALOG_COLUMNS`;
- `trips/<trip_id>.parquet`: time_s, speed_mps, accel_mps2, distance_m and whatever optional
  channels the log had (e.g. p_engine_w); the trip's catalog row (all but `file`) and its
  provenance in the file's key-value metadata, so the catalog can be rebuilt from the trips;
- `manifest.json` (source file -> sha256, settings hash, status, trips), `quarantine.json`
  (rejected files and why), `.ingest.lock` (held by a running ingest).

A trip id is a name inside the catalog, never a path. A relative `catalog_dir` is looked up in the
working directory, else in the repository, so the shipped `data/catalog` works anywhere. Loading a
trip as a `Cycle` is `hevems_cli.cycles.load_trip` (cycles depends on this module, not the reverse).
"""

from __future__ import annotations

import difflib
import functools
import re
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow.parquet as pq
from omegaconf import OmegaConf

from hevems_cli.errors import InputError
from hevems_cli.paths import CONF_DIR, resolve_input

if TYPE_CHECKING:  # imported where a table is read: `hev dp` never needs pandas (~0.3 s CPU)
    import pandas as pd

CATALOG = "catalog.parquet"
MANIFEST = "manifest.json"
QUARANTINE = "quarantine.json"
TRIPS_DIR = "trips"
LOCK = ".ingest.lock"
TRIP_SUFFIX = ".parquet"

# the columns of catalog.parquet, in order, with the type each has (how a rebuild parses the
# trip files' text metadata back)
CATALOG_COLUMNS: dict[str, type] = {
    "trip_id": str, "source": str, "vehicle_id": str, "start_time": str,
    "duration_s": float, "distance_km": float, "samples": int, "max_speed_kmh": float,
    "mean_speed_kmh": float, "idle_fraction": float, "sample_rate_hz": float, "resample_dt_s": float,
    "repairs": int, "repaired_s": float, "max_gap_s": float, "channel_repairs": int,
    "channel_gaps_s": float, "start_reason": str, "end_reason": str, "channels": str, "rows_in": int,
    "source_file": str, "source_sha256": str, "config_sha256": str, "content_sha256": str, "file": str,
}
# letters, digits, '_', '-', '.' and '~', not starting with '.': a file name, never a path
_TRIP_ID = re.compile(r"[A-Za-z0-9_~-][A-Za-z0-9_.~-]*")


def check_trip_id(trip_id: str, what: str = "cycle.trip_id") -> str:
    """The id itself when it is a plain name inside the catalog; a one-line error otherwise."""
    tid = str(trip_id)
    if not _TRIP_ID.fullmatch(tid) or ".." in tid:
        raise InputError(f"{what}: {tid!r} is not a trip id (a name inside the catalog: letters, digits, "
                         f"'_', '-', '.', '~'; not a path)")
    return tid


def trip_relpath(trip_id: str) -> str:
    """Where a trip lives inside a catalog folder (the catalog's `file` column)."""
    return f"{TRIPS_DIR}/{check_trip_id(trip_id)}{TRIP_SUFFIX}"


def trip_path(root: Path, trip_id: str) -> Path:
    return Path(root) / trip_relpath(trip_id)


def catalog_frame(rows: list[dict]) -> pd.DataFrame:
    """catalog.parquet's table from catalog rows (exactly the columns of CATALOG_COLUMNS)."""
    import pandas as pd  # lazy: see TYPE_CHECKING above

    for r in rows:
        if set(r) != set(CATALOG_COLUMNS):
            raise ValueError(f"catalog row columns {sorted(set(r) ^ set(CATALOG_COLUMNS))} differ from the layout")
    return pd.DataFrame(rows, columns=list(CATALOG_COLUMNS))


def read_metadata(path: Path) -> dict:
    """A trip file's key-value metadata (its catalog row and provenance), as text."""
    try:
        raw = pq.read_schema(path).metadata or {}
    except Exception as exc:  # any Parquet failure is a bad file, reported in one line
        raise InputError(f"{path}: corrupt trip file ({type(exc).__name__}: {str(exc)[:120]})") from exc
    return {k.decode(): v.decode() for k, v in raw.items() if not k.startswith(b"pandas")}


def row_from_metadata(path: Path) -> dict:
    """The catalog row a trip file carries (for a rebuild); a one-line error when it lacks one."""
    meta = read_metadata(path)
    missing = [c for c in CATALOG_COLUMNS if c != "file" and c not in meta]
    if missing:
        raise InputError(f"{path}: trip metadata lacks {missing[:4]}: not written by `hev ingest`")
    if meta["trip_id"] != path.stem:
        raise InputError(f"{path}: metadata names trip {meta['trip_id']!r}, not {path.stem!r}")
    row = {c: CATALOG_COLUMNS[c](float(meta[c])) if CATALOG_COLUMNS[c] is int else CATALOG_COLUMNS[c](meta[c])
           for c in CATALOG_COLUMNS if c != "file"}
    row["file"] = trip_relpath(path.stem)
    return row


def read_catalog_file(path: Path) -> pd.DataFrame:
    """catalog.parquet itself; a corrupt one is a one-line error that says how to rebuild it."""
    import pandas as pd  # lazy: see TYPE_CHECKING above

    try:
        return pd.read_parquet(path)
    except Exception as exc:
        raise InputError(f"{path}: corrupt catalog ({type(exc).__name__}: {str(exc)[:100]}); rebuild it from "
                         f"the trip files: hev ingest output={path.parent} ingest.rebuild_catalog=true") from exc


def _root(catalog_dir: str | Path) -> Path:
    root = resolve_input(catalog_dir)
    if not (root / CATALOG).exists():
        raise InputError(f"cycle.catalog_dir: {catalog_dir}: no {CATALOG} there (run `hev ingest` first)")
    return root


def read_catalog(catalog_dir: str | Path) -> pd.DataFrame:
    return read_catalog_file(_root(catalog_dir) / CATALOG)


def find_trip(catalog_dir: str | Path, trip_id: str) -> Path:
    """The file of trip `trip_id` in the catalog; unknown ids get the nearest names as a hint."""
    tid = check_trip_id(trip_id)
    root = _root(catalog_dir)
    path = trip_path(root, tid)
    if not path.exists():
        ids = read_catalog_file(root / CATALOG)["trip_id"].astype(str).tolist()
        near = difflib.get_close_matches(tid, ids, n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(near)}?" if near else f" ({len(ids)} trips; `hev cycles` lists them)"
        raise InputError(f"cycle.trip_id: '{tid}' is not a trip in {root}{hint}")
    return path


def read_trip_file(path: Path, columns: list[str] | None = None) -> pd.DataFrame:
    """A trip file's table; a corrupt file is a one-line error naming it."""
    import pandas as pd  # lazy: see TYPE_CHECKING above

    try:
        return pd.read_parquet(path, columns=columns)
    except Exception as exc:
        raise InputError(f"{path}: corrupt trip file ({type(exc).__name__}: {str(exc)[:120]}); re-run "
                         f"`hev ingest` on its source to rewrite it") from exc


def load_trip_frame(catalog_dir: str | Path, trip_id: str) -> pd.DataFrame:
    """Every column of a trip at 1 s, e.g. the logged `p_engine_w` that `expert=logged` uses."""
    path = find_trip(catalog_dir, trip_id)
    df = read_trip_file(path)
    df.attrs.update(read_metadata(path))
    return df


def named_trips() -> dict[str, dict]:
    """conf/cycle/*.yaml entries that name a catalog trip (cycle1, cycle2): name -> their fields (a
    copy the caller may change)."""
    files = tuple((str(f), (st := f.stat()).st_mtime_ns, st.st_size)
                  for f in sorted((CONF_DIR / "cycle").glob("*.yaml")))
    return {name: dict(node) for name, node in _named_trips(files).items()}


@functools.lru_cache(maxsize=4)
def _named_trips(files: tuple[tuple[str, int, int], ...]) -> dict[str, dict]:
    # read once per set of file versions: `resolve_cycle` asks for every trip it resolves (an SDP
    # driver model of 30 trips parsed the 16 YAML files 30 times)
    out = {}
    for path, _mtime_ns, _size in files:
        node = OmegaConf.to_container(OmegaConf.load(path))
        if isinstance(node, dict) and node.get("kind") == "catalog" and node.get("trip_id"):
            out[Path(path).stem] = node
    return out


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
