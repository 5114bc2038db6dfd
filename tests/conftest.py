"""Shared fixtures: an isolated working directory with its own MLflow store."""

from __future__ import annotations

import os

import pytest

os.environ.setdefault("HEV_NO_PROGRESS", "1")


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """cwd = tmp_path, MLflow store = tmp_path/mlflow.db; yields tmp_path."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    return tmp_path
