"""hevems_dev.samples rewrites the shipped synthetic 10 Hz logs byte for byte (so the shipped
catalog's manifest, which hashes them, stays current)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from hevems_cli.paths import REPO_ROOT
from hevems_dev import samples

SHIPPED = REPO_ROOT / "data" / "raw" / "can10hz_sample"


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.mark.slow
def test_a_rerun_rewrites_the_shipped_samples_byte_for_byte(tmp_path):
    written = samples.make_samples(tmp_path, str(REPO_ROOT / "data" / "catalog"))
    assert sorted(p.name for p in written) == sorted(name for name, _ in samples.SAMPLES)
    for p in written:
        assert _sha(p) == _sha(SHIPPED / p.name), p.name

