"""The catalog folder: trips/<trip_id>.parquet, catalog.parquet, quarantine.json, manifest.json.

Idempotent and content-addressed: a source file whose sha256 and source settings match the
manifest is not read again; a trip whose content hash matches the file on disk is not rewritten;
the catalog, manifest and quarantine are rewritten only when their content changes. Every write is
a temporary file renamed into place (hevems_cli.io), so an interrupted ingest leaves no partial file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from hevems_cli.io import write_json_atomic, write_parquet_atomic
from hevems_cli.paths import SHIPPED_ROOT

CATALOG = "catalog.parquet"
QUARANTINE = "quarantine.json"
MANIFEST = "manifest.json"
TRIPS_DIR = "trips"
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


def _read_json(path: Path, default):
    if not path.exists():
        return default
    return json.loads(path.read_text())


@dataclass
class Store:
    root: Path
    catalog: pd.DataFrame
    manifest: dict
    quarantine: list
    written: list[str] = field(default_factory=list)

    @classmethod
    def open(cls, root: Path) -> Store:
        root = Path(root)
        cat = pd.read_parquet(root / CATALOG) if (root / CATALOG).exists() else pd.DataFrame()
        return cls(root, cat, _read_json(root / MANIFEST, {}), _read_json(root / QUARANTINE, []))

    def unchanged(self, key: str, sha256: str, config_sha256: str) -> dict | None:
        """The manifest entry of a file already ingested exactly like this (its trips all on disk)."""
        e = self.manifest.get(key)
        if not e or e.get("sha256") != sha256 or e.get("config_sha256") != config_sha256:
            return None
        if e.get("status") == "ok" and not all((self.root / TRIPS_DIR / f"{t}.parquet").exists()
                                               for t in e.get("trips", [])):
            return None
        return e

    def write_trip(self, trip) -> bool:
        """Write a trip unless the same content is already there; True when written."""
        import pyarrow.parquet as pq

        path = self.root / TRIPS_DIR / f"{trip.trip_id}.parquet"
        if path.exists():
            try:
                meta = pq.read_schema(path).metadata or {}
                if meta.get(b"content_sha256", b"").decode() == trip.metadata["content_sha256"] and \
                        meta.get(b"config_sha256", b"").decode() == trip.metadata["config_sha256"]:
                    return False
            except Exception:  # an unreadable file is simply replaced
                pass
        write_parquet_atomic(trip.frame, path, trip.metadata, **PARQUET_OPTIONS)
        self.written.append(path.name)
        return True

    def record(self, key: str, entry: dict, rows: list[dict], rejected: dict | None) -> None:
        """Replace everything known about one source file with this run's result."""
        old = self.manifest.get(key, {})
        stale = set(old.get("trips", [])) - {r["trip_id"] for r in rows}
        for t in stale:
            (self.root / TRIPS_DIR / f"{t}.parquet").unlink(missing_ok=True)
        self.manifest[key] = entry
        if len(self.catalog):
            self.catalog = self.catalog[self.catalog["source_file"] != key]
        if rows:
            new = pd.DataFrame(rows)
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
        old = pd.read_parquet(path) if path.exists() else None
        if old is None or not old.equals(cat):
            write_parquet_atomic(cat, path, {"what": "hev ingest catalog: one row per trip"})
            out.append(CATALOG)
        for name, obj in ((MANIFEST, dict(sorted(self.manifest.items()))),
                          (QUARANTINE, sorted(self.quarantine, key=lambda q: q["file"]))):
            p = self.root / name
            if not p.exists() or _read_json(p, None) != json.loads(json.dumps(obj)):
                write_json_atomic(p, obj)
                out.append(name)
        self.written += out
        return out
