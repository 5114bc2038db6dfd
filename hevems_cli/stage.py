"""The glue between the CLI, Hydra and a pipeline module.

`hev STAGE ARGS...` -> `run_hydra(STAGE, ARGS)` -> `@hydra.main(config_name=STAGE)` ->
`StageTask(STAGE)(cfg)`, which types the config, opens the MLflow run, calls
`pipelines.STAGE.run(cfg, out_dir, run) -> summary`, writes `summary.json` atomically and logs it.

A pipeline raises `HevError` for bad input: the user sees one line `hev STAGE: error: ...`,
the run is FAILED, the exit code is 2 (in a multirun the job is FAILED and the sweep goes on).
"""

from __future__ import annotations

import importlib
import logging
import sys
import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from hevems_cli.configs import register_configs
from hevems_cli.errors import HevError
from hevems_cli.io import write_json_atomic
from hevems_cli.paths import CONF_DIR

register_configs()
log = logging.getLogger("hev")


def _fail(stage: str, msg: str, code: int = 2) -> None:
    print(f"hev {stage}: error: {msg}", file=sys.stderr)
    sys.exit(code)


class StageTask:
    """The Hydra task function of one stage (a picklable object, for the joblib launcher)."""

    def __init__(self, stage: str):
        self.stage = stage

    def __call__(self, cfg: DictConfig):
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        from hevems_cli import tracking

        hc = HydraConfig.get()
        multirun = hc.mode == RunMode.MULTIRUN
        out_dir = Path(hc.runtime.output_dir)
        sweep_dir = Path(hc.sweep.dir) if multirun else None
        typed = OmegaConf.to_object(cfg)
        module = importlib.import_module(f"pipelines.{self.stage}")
        t0 = time.perf_counter()
        try:
            with tracking.stage_run(self.stage, cfg, out_dir, sweep_dir) as run:
                summary = dict(module.run(typed, out_dir, run))
                summary.setdefault("wall_s", time.perf_counter() - t0)
                summary["mlflow_run_id"] = run.run_id
                write_json_atomic(out_dir / "summary.json", summary)
                run.log_metrics(summary)
        except HevError as exc:
            if multirun:
                log.error("job failed: %s", exc)
                print(f"hev {self.stage}: job {hc.job.num} failed: {exc}", file=sys.stderr)
                return None
            _fail(self.stage, str(exc))
        except Exception as exc:
            if multirun:
                log.exception("job failed")
                print(f"hev {self.stage}: job {hc.job.num} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
                return None
            raise
        print(f"hev {self.stage}: wrote {out_dir / 'summary.json'}")
        return summary


def _one_line(exc: BaseException) -> str:
    """Hydra/OmegaConf's multi-line message folded into one line that keeps the key and reason."""
    parts: list[str] = []
    key = None
    while exc is not None:
        for ln in str(exc).splitlines():
            ln = ln.strip()
            if ln.startswith("full_key:"):
                key = key or ln.split(":", 1)[1].strip()
            elif ln and "$VALUE" not in ln and not ln.startswith(("object_type", "reference_type", "To append", "Set the env")):
                if ln not in parts:
                    parts.append(ln)
        exc = exc.__cause__ or exc.__context__
    head = "; ".join(parts[:4]) or "invalid configuration"
    if key and key not in head:
        head = f"{head} (key: {key})"
    return " ".join(head.split())


def validate_overrides(stage: str, overrides: list[str]) -> None:
    """Compose and type the config once, so a typo fails in one line naming the key."""
    from hydra import compose, initialize_config_dir

    try:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name=stage):
            cfg = compose(config_name=stage, overrides=overrides)
            OmegaConf.to_object(cfg)
    except Exception as exc:  # Hydra/OmegaConf errors: composition, unknown key, wrong type
        _fail(stage, f"config: {_one_line(exc)}")


def _needs_hydra_itself(args: list[str]) -> bool:
    flags = {"-m", "--multirun", "--cfg", "-c", "--help", "-h", "--hydra-help", "--info", "-i",
             "--resolve", "--package", "-p", "--shell-completion", "-sc", "--config-dir", "-cd",
             "--config-name", "-cn", "--config-path", "-cp", "--experimental-rerun"}
    return any(a.split("=", 1)[0] in flags for a in args)


def run_hydra(stage: str, args: list[str]) -> None:
    """Hand `args` (Hydra override grammar) to `@hydra.main` of `stage`."""
    import hydra

    if not _needs_hydra_itself(args):
        validate_overrides(stage, [a for a in args if not a.startswith("hydra.")])
    sys.argv = [f"hev {stage}", *args]
    main = hydra.main(config_path=str(CONF_DIR), config_name=stage, version_base="1.3")(StageTask(stage))
    main()
