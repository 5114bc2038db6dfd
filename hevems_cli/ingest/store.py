"""Writing the catalog folder (layout: hevems_cli.catalog): trips, catalog, quarantine, manifest.

Idempotent and content-addressed: a source file whose sha256 and source settings match the
manifest is not read again; a trip whose content hash matches the file on disk is not rewritten;
the catalog, manifest and quarantine are rewritten only when their content changes. Every write is
a temporary file renamed into place (hevems_cli.io), so an interrupted ingest leaves no partial file.
One ingest at a time per folder: `locked(root)` holds an flock on the folder's lock file for the
whole read-modify-write, so two ingests into one folder never lose each other's rows. Trip ids are
unique: a trip whose id another source file already owns gets a suffix from its file's name hash.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq

from hevems_cli.catalog import (
    CATALOG,
    LOCK,
    MANIFEST,
    QUARANTINE,
    TRIPS_DIR,
    catalog_frame,
    read_catalog_file,
    row_from_metadata,
    trip_path,
)
from hevems_cli.errors import InputError
from hevems_cli.io import stage_parquet, write_failed, write_json_atomic, write_parquet_atomic
from hevems_cli.paths import SHIPPED_ROOT

# float columns compress poorly with the defaults; zstd + byte-stream-split (no dictionary) saves ~35 %
PARQUET_OPTIONS = {"compression": "zstd", "use_dictionary": False, "use_byte_stream_split": True}


def file_key(path: Path) -> str:
    """How a source file is named in the catalog: `data/...` if shipped (the same name in a
    checkout and in an installed wheel), else absolute."""
    p = Path(path).resolve()
    try:
        return p.relative_to(SHIPPED_ROOT).as_posix()
    except ValueError:
        return p.as_posix()


def _read_json(path: Path, default, kind: type):
    if not path.exists():
        return default
    try:
        obj = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as exc:
        obj = exc
    if not isinstance(obj, kind):
        raise InputError(f"{path}: corrupt ({'not JSON' if isinstance(obj, Exception) else 'wrong shape'}); "
                         f"rebuild the catalog from the trip files: hev ingest output={path.parent} "
                         f"ingest.rebuild_catalog=true")
    return obj


@contextlib.contextmanager
def locked(root: Path, wait: bool = True) -> Iterator[None]:
    """Hold the folder's ingest lock (fcntl.flock); a second ingest waits (or, wait=False, stops),
    saying so in one line."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    path = root / LOCK
    # the lock file is opened, never written: a rerun that changes nothing touches nothing
    with open(path, "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EACCES):
                raise
            if not wait:
                raise InputError(f"output: {root} is being written by another ingest (it holds {path}); "
                                 f"try again when it has finished") from exc
            print(f"hev ingest: {root} is being written by another ingest (it holds {path}); waiting for it ...",
                  file=sys.stderr, flush=True)
            fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def rebuild_catalog(root: Path) -> tuple[pd.DataFrame, list[str]]:
    """The catalog table from the trip files' own metadata; the names of unreadable trip files."""
    rows, bad = [], []
    for p in sorted((Path(root) / TRIPS_DIR).glob("*.parquet")):
        try:
            rows.append(row_from_metadata(p))
        except InputError:
            bad.append(p.name)
    return catalog_frame(rows), bad


def id_suffix(key: str) -> str:
    """The suffix that makes a colliding trip id unique: stable for its source file."""
    return hashlib.sha256(key.encode()).hexdigest()[:8]


@dataclass
class Store:
    root: Path
    catalog: pd.DataFrame
    manifest: dict
    quarantine: list
    written: list[str] = field(default_factory=list)
    unreadable_trips: list[str] = field(default_factory=list)

    @classmethod
    def open(cls, root: Path, rebuild: bool = False) -> Store:
        """The folder's current state; `rebuild`: the catalog from the trip files and an empty
        manifest (every source file is read again), for a corrupt or lost catalog/manifest."""
        root = Path(root)
        if rebuild:
            cat, bad = rebuild_catalog(root)
            try:
                quarantine = _read_json(root / QUARANTINE, [], list)
            except InputError:
                quarantine = []
            return cls(root, cat, {}, quarantine, unreadable_trips=bad)
        cat = read_catalog_file(root / CATALOG) if (root / CATALOG).exists() else catalog_frame([])
        return cls(root, cat, _read_json(root / MANIFEST, {}, dict), _read_json(root / QUARANTINE, [], list))

    def unchanged(self, key: str, sha256: str, config_sha256: str) -> dict | None:
        """The manifest entry of a file already ingested exactly like this (its trips all on disk)."""
        e = self.manifest.get(key)
        if not e or e.get("sha256") != sha256 or e.get("config_sha256") != config_sha256:
            return None
        if e.get("status") == "ok" and not all(trip_path(self.root, t).exists() for t in e.get("trips", [])):
            return None
        return e

    def staging(self, key: str) -> Staging:
        """Where the trips of source file `key` go as they are made (Staging)."""
        others = self.catalog["trip_id"][self.catalog["source_file"] != key] if len(self.catalog) else []
        return Staging(self, key, set(map(str, others)))

    def same_on_disk(self, path: Path, trip) -> bool:
        """The trip file at `path` holds this trip already (same content, config and source)."""
        if not path.exists():
            return False
        try:
            meta = pq.read_schema(path).metadata or {}
        except Exception:  # an unreadable file is simply replaced
            return False
        return all(meta.get(k.encode(), b"").decode() == trip.metadata[k]
                   for k in ("content_sha256", "config_sha256", "source_file"))

    def record(self, key: str, entry: dict, rows: list[dict], rejected: dict | None) -> None:
        """Replace everything known about one source file with this run's result."""
        mine = self.catalog["source_file"] == key if len(self.catalog) else None
        before = set(self.manifest.get(key, {}).get("trips", []))
        if mine is not None:
            before |= set(map(str, self.catalog["trip_id"][mine]))
        for t in before - {r["trip_id"] for r in rows}:
            trip_path(self.root, t).unlink(missing_ok=True)
        self.manifest[key] = entry
        if mine is not None:
            self.catalog = self.catalog[~mine]
        if rows:
            new = catalog_frame(rows)
            self.catalog = new if not len(self.catalog) else pd.concat([self.catalog, new], ignore_index=True)
        self.quarantine = [q for q in self.quarantine if q.get("file") != key]
        if rejected:
            self.quarantine.append(rejected)

    def save(self) -> list[str]:
        """Write catalog, manifest and quarantine where they changed; the names written."""
        self.root.mkdir(parents=True, exist_ok=True)
        out = []
        cat = self.catalog
        if len(cat):
            cat = cat.sort_values("trip_id").reset_index(drop=True)
        path = self.root / CATALOG
        try:
            old = pd.read_parquet(path) if path.exists() else None
        except Exception:  # a corrupt catalog being rebuilt
            old = None
        if old is None or not old.equals(cat):
            write_parquet_atomic(cat, path, {"what": "hev ingest catalog: one row per trip"})
            out.append(CATALOG)
        for name, obj in ((MANIFEST, dict(sorted(self.manifest.items()))),
                          (QUARANTINE, sorted(self.quarantine, key=lambda q: q["file"]))):
            p = self.root / name
            try:
                same = p.exists() and json.loads(p.read_text()) == json.loads(json.dumps(obj))
            except (ValueError, UnicodeDecodeError):
                same = False
            if not same:
                write_json_atomic(p, obj)
                out.append(name)
        self.written += out
        return out


@dataclass
class Staging:
    """One source file's trips, each written as soon as it is made (a temporary file beside its
    place, so a file's trips are not all held in memory), renamed into place only once the whole
    file has passed (`commit`), else removed (`discard`): a rejected file still leaves nothing.
    Trip ids are unique: a trip whose id another source file (or an earlier trip of this one)
    already has gets a suffix from the file's name hash; never an overwrite."""

    store: Store
    key: str
    taken: set[str]
    files: list[tuple[Path, Path]] = field(default_factory=list)  # (temporary, final)

    def add(self, trip):
        """The trip under its unique id, its file staged unless the same content is on disk."""
        tid, n = trip.trip_id, 1
        while tid in self.taken:
            tid = f"{trip.trip_id}-{id_suffix(self.key if n == 1 else f'{self.key}#{n}')}"
            n += 1
        self.taken.add(tid)
        trip = trip if tid == trip.trip_id else trip.renamed(tid)
        path = trip_path(self.store.root, trip.trip_id)
        if not self.store.same_on_disk(path, trip):
            self.files.append((stage_parquet(trip.frame, path, trip.metadata, **PARQUET_OPTIONS), path))
        return trip

    def commit(self) -> int:
        """Rename the staged trips into place; how many were written."""
        for tmp, path in self.files:
            try:
                os.replace(tmp, path)
            except OSError as exc:
                raise write_failed(path, exc) from exc
            self.store.written.append(path.name)
        n, self.files = len(self.files), []
        return n

    def discard(self) -> None:
        for tmp, _path in self.files:
            tmp.unlink(missing_ok=True)
        self.files = []
