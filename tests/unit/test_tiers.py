"""The test tiers: every test file sits in tests/unit/ or tests/integration/, and each test carries
its folder's marker (added by tests/conftest.py), so `-m unit` is the fast tier `make test-fast` runs."""

from __future__ import annotations

import os
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parents[1]
TIERS = ("unit", "integration")


def test_every_test_file_is_in_a_tier_folder():
    loose = sorted(p.relative_to(TESTS).as_posix() for p in TESTS.rglob("test_*.py")
                   if p.relative_to(TESTS).parts[0] not in TIERS)
    assert not loose, f"move these into tests/unit/ or tests/integration/: {loose}"


def test_file_names_are_unique_across_tiers():
    """pytest's default import mode puts each folder on sys.path: two test_x.py would collide."""
    names = [p.name for p in TESTS.rglob("test_*.py")]
    assert len(names) == len(set(names)), sorted(n for n in set(names) if names.count(n) > 1)


def test_tier_markers_are_registered():
    cfg = tomllib.loads((TESTS.parent / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    registered = {m.split(":")[0] for m in cfg["markers"]}
    assert set(TIERS) <= registered and "--strict-markers" in cfg["addopts"]


def test_this_test_carries_its_folders_marker_and_not_the_other(request):
    assert request.node.get_closest_marker("unit") is not None
    assert request.node.get_closest_marker("integration") is None


def test_make_recipes_write_bytecode_whatever_the_shell_says(tmp_path):
    """The Makefile unexports PYTHONDONTWRITEBYTECODE: with it set, every `hev` process and test worker
    of `make test` would compile the package and the test files again (Python's default is to keep
    them in __pycache__/). A probe target appended to the real Makefile prints what its recipe sees."""
    make = shutil.which("make")
    if make is None:
        pytest.skip("no make on this machine")
    probe = tmp_path / "probe.mk"
    probe.write_text('probe:\n\t@echo "[$$PYTHONDONTWRITEBYTECODE]"\n')
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    out = subprocess.run([make, "-s", "--no-print-directory", "-f", "Makefile", "-f", str(probe), "probe"],
                         cwd=TESTS.parent, env=env, capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
