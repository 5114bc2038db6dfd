"""`StageRun`: the MLflow run a stage is handed, and what every run logs (flattened config, tags).

- One experiment per stage (`hev-<stage>`), one run per stage job, the resolved config flattened
  to dotted params, `.hydra/` and `summary.json` as artifacts, tags for upstream runs and input
  content hashes, and the host and pid of the process (`liveness.process_tags`).
- A store that stops answering mid-run is a one-line `HevError`, the local outputs kept.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from hevems_cli import interrupts
from hevems_cli.errors import HevError
from hevems_cli.tracking.liveness import process_tags
from hevems_cli.tracking.store import store_error


def flatten(cfg, prefix: str = "") -> dict[str, str]:
    """A resolved config as dotted keys -> strings (MLflow params)."""
    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=True)
    out: dict[str, str] = {}
    if isinstance(cfg, dict):
        for k, v in cfg.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif isinstance(cfg, list):
        out[prefix[:-1]] = ",".join(map(str, cfg))[:6000]
    else:
        out[prefix[:-1]] = str(cfg)[:6000]
    return out


def run_tags(stage: str, tcfg, out_dir: Path, extra: dict | None) -> dict[str, str]:
    """The tags every stage run gets: its stage, output folder and process, `tracking.tags`, `extra`."""
    tags = {"hev.stage": stage, "hev.output_dir": str(Path(out_dir).resolve()), **process_tags()}
    tags.update(dict(tcfg.tags or {}))
    tags.update(extra or {})
    return tags


class StageRun:
    """An open MLflow run; every method is a no-op when tracking is disabled (run_id None).

    `client` is this run's own MLflow client; a `JournalRun` (background mode) has none, though
    it is `active`: a stage that reads the store makes its own client (`tracking.client`).

    A store that stops answering mid-run is a one-line `HevError` saying where the local outputs
    are (they are kept), not an MLflow traceback."""

    def __init__(self, client=None, run_id: str | None = None, experiment: str | None = None,
                 store: str | None = None, out_dir: Path | None = None):
        self.client = client
        self.run_id = run_id
        self.experiment = experiment
        self.store = store
        self.out_dir = out_dir

    @property
    def active(self) -> bool:
        return self.run_id is not None

    # a stage draws its figures itself unless its run can leave them to a recorder (JournalRun)
    defers_figures = False

    def _call(self, method: str, *args, **kwargs):
        try:
            with interrupts.shielded():  # a signal waits for the store call's end (interrupts.py)
                return getattr(self.client, method)(*args, **kwargs)
        except Exception as exc:  # MLflow / SQLAlchemy / HTTP errors have no common base class
            kept = f"; local outputs are kept in {self.out_dir}" if self.out_dir is not None else ""
            err = store_error(self.store or "?", exc, method)
            raise HevError(f"{err}{kept}") from exc

    # mlflow.entities imports lazily like client() does: mlflow costs ~1.3 s to import (measured),
    # which a stage with tracking.enabled=false must not pay
    def log_params(self, params: dict) -> None:
        if not self.active:
            return
        from mlflow.entities import Param

        items = [Param(k, str(v)) for k, v in params.items()]
        for i in range(0, len(items), 100):
            self._call("log_batch", self.run_id, params=items[i:i + 100])

    def log_metrics(self, metrics: dict, step: int | None = None) -> None:
        if not self.active:
            return
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [
            Metric(k, float(v), now, step or 0)
            for k, v in metrics.items()
            if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(float(v))
        ]
        for i in range(0, len(items), 500):
            self._call("log_batch", self.run_id, metrics=items[i:i + 500])

    def log_metric_series(self, key: str, values, start_step: int = 0) -> None:
        """A whole curve (e.g. reward per episode) in a few batched calls."""
        if not self.active:
            return
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [Metric(key, float(v), now, start_step + i) for i, v in enumerate(values) if math.isfinite(float(v))]
        for i in range(0, len(items), 500):
            self._call("log_batch", self.run_id, metrics=items[i:i + 500])

    def set_tags(self, tags: dict) -> None:
        if not self.active:
            return
        from mlflow.entities import RunTag

        self._call("log_batch", self.run_id, tags=[RunTag(k, str(v)) for k, v in tags.items()])

    def link_upstream(self, role: str, run_id: str | None) -> None:
        """Tag `upstream.<role>` with the run id this run consumed (DP run, train run ...)."""
        if run_id:
            self.set_tags({f"upstream.{role}": run_id})

    def input_hash(self, name: str, digest: str) -> None:
        self.set_tags({f"input_sha256.{name}": digest})

    def log_artifact(self, path: Path, artifact_path: str | None = None) -> None:
        if self.active and Path(path).exists():
            self._call("log_artifact", self.run_id, str(path), artifact_path)

    def log_artifacts(self, path: Path, artifact_path: str | None = None) -> None:
        if self.active and Path(path).is_dir():
            self._call("log_artifacts", self.run_id, str(path), artifact_path)

    def artifact_uri(self) -> str | None:
        if not self.active:
            return None
        return self._call("get_run", self.run_id).info.artifact_uri

    def finish(self, status: str) -> None:
        """Log `.hydra/` and `summary.json` from the output folder, then close the run `status`."""
        try:
            self.log_artifacts(Path(self.out_dir) / ".hydra", ".hydra")
            self.log_artifact(Path(self.out_dir) / "summary.json")
        finally:
            self._call("set_terminated", self.run_id, status)
