"""The integration tier's zygote: one per worker, started at the worker's first integration test
(tests/hev_zygote.py). Tests that start `hev` through `HEV_FAST` get a forked one; a fresh process
(`HEV`, `python -m hevems_cli.cli`) is unaffected."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def hev_zygote(tmp_path_factory):
    from tests import hev_zygote

    proc = hev_zygote.start(tmp_path_factory.mktemp("zygote"))
    yield proc
    os.environ.pop(hev_zygote.ENV_VAR, None)
    proc.terminate()
    proc.wait(timeout=30)
