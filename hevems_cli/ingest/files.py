"""Which files an ingest reads, and the hash of the settings that shape their output."""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from hevems_cli.configs.ingest import SourceConfig
from hevems_cli.errors import InputError
from hevems_cli.ingest.process import INGEST_VERSION
from hevems_cli.io import sha256_json
from hevems_cli.paths import resolve_input


def list_files(where: str, src: SourceConfig) -> list[Path]:
    """A file, or the files in a folder matching the source's patterns (sorted, no hidden/lock files)."""
    p = resolve_input(where)
    if p.is_file():
        return [p]
    if not p.is_dir():
        raise InputError(f"input: {where}: no such file or folder")
    found: set[Path] = set()
    for pattern in src.patterns:
        found.update(p.rglob(pattern) if src.recursive else p.glob(pattern))
    files = sorted(f for f in found if f.is_file() and not f.name.startswith((".", "~$")))
    if not files:
        raise InputError(f"input: {p}: no files matching {list(src.patterns)} (source {src.name})")
    return files


def config_sha256(src: SourceConfig) -> str:
    """Everything in the source config that changes what a file produces (not where it came from)."""
    d = asdict(src)
    for k in ("input", "description", "patterns", "recursive"):
        d.pop(k, None)
    return sha256_json({"source": d, "version": INGEST_VERSION})
