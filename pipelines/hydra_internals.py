"""The parts of Hydra's private API the stage runner uses: the only importer of `hydra._internal`.

`runner.run_single` runs a plain single job with the config composed ONCE (what `Hydra.run` does,
without `@hydra.main`'s run-mode probe and our separate check composition: each costs ~0.1 s of a
1.5 s `hev dp`). That takes Hydra's own plumbing, which Hydra does not promise to keep:

- `hydra._internal.hydra.Hydra.create_main_hydra2(task_name=, config_search_path=)`: the app
  object `@hydra.main` makes (config loader, job name);
- `Hydra.compose_config(config_name, overrides, run_mode=, with_log_configuration=)`: the job's
  config with its `hydra` node, composed the way `Hydra.run` composes it;
- `Hydra.config_loader` (set by `Hydra.__init__(task_name, config_loader)`): handed to the job's
  `HydraContext`;
- `hydra._internal.utils.create_config_search_path(search_path_dir)`: the search path of conf/;
- `hydra._internal.utils.run_and_report(func)`: Hydra's error report around the job (what
  `@hydra.main` prints for an exception);
- `hydra._internal.callbacks.Callbacks(config)` and its `on_run_start` / `on_run_end(config=,
  config_name=, ...)`: the callbacks of conf/hydra/default.yaml around the job, as `Hydra.run`;
- semi-public, called with Hydra's own keywords: `hydra.core.utils.run_job(hydra_context=,
  task_function=, config=, job_dir_key=, job_subdir_key=, configure_logging=)` and
  `hydra.types.HydraContext(config_loader=, callbacks=)`.

`check_compatible()` checks that every one exists and takes the arguments we pass (tests call it:
tests/unit/test_hydra_internals.py); a missing one is `HydraIncompatible`, naming the symbol and the
installed Hydra version. The other stage paths (`-m`, Hydra's flags) use `@hydra.main` only.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass
from functools import cache

import hydra
from hydra.types import RunMode
from omegaconf import DictConfig


class HydraIncompatible(RuntimeError):
    """The installed Hydra lacks (or changed) a part of its private API that hev uses."""


@dataclass(frozen=True)
class Internal:
    module: str
    name: str  # dotted path inside the module (a class attribute: "Hydra.compose_config")
    positional: int  # how many positional arguments we pass (`self` included for a method)
    keywords: tuple[str, ...]  # the keyword arguments we pass
    why: str


USED = {
    "create_main_hydra2": Internal("hydra._internal.hydra", "Hydra.create_main_hydra2", 0,
                                   ("task_name", "config_search_path"), "the app of a single run"),
    "compose_config": Internal("hydra._internal.hydra", "Hydra.compose_config", 3,
                               ("run_mode", "with_log_configuration"), "composing a single run's config"),
    "hydra": Internal("hydra._internal.hydra", "Hydra", 0, ("task_name", "config_loader"),
                      "the app class (its config_loader goes into the job's HydraContext)"),
    "create_config_search_path": Internal("hydra._internal.utils", "create_config_search_path", 1, (),
                                          "the search path of conf/"),
    "run_and_report": Internal("hydra._internal.utils", "run_and_report", 1, (), "Hydra's error report"),
    "callbacks": Internal("hydra._internal.callbacks", "Callbacks", 1, (), "the run callbacks"),
    "on_run_start": Internal("hydra._internal.callbacks", "Callbacks.on_run_start", 1,
                             ("config", "config_name"), "the run callbacks"),
    "on_run_end": Internal("hydra._internal.callbacks", "Callbacks.on_run_end", 1,
                           ("config", "config_name", "job_return"), "the run callbacks"),
    "run_job": Internal("hydra.core.utils", "run_job", 0, ("hydra_context", "task_function", "config",
                        "job_dir_key", "job_subdir_key", "configure_logging"), "running the job"),
    "hydra_context": Internal("hydra.types", "HydraContext", 0, ("config_loader", "callbacks"),
                              "the job's Hydra context"),
}


def _problem(use: Internal) -> str | None:
    """What is wrong with `use` in the installed Hydra (None: nothing)."""
    try:
        obj = importlib.import_module(use.module)
        for part in use.name.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError) as exc:
        return f"is missing ({exc})"
    try:
        inspect.signature(obj).bind(*range(use.positional), **dict.fromkeys(use.keywords))
    except TypeError as exc:
        shown = ", ".join([*(["_"] * use.positional), *(f"{k}=" for k in use.keywords)])
        return f"does not take ({shown}): {exc}"
    except ValueError:  # no signature to read (a builtin): exists, nothing more to check
        return None
    return None


def _error(problems: list[str]) -> HydraIncompatible:
    return HydraIncompatible(f"Hydra {hydra.__version__} is not the Hydra hev runs on: {'; '.join(problems)} "
                             "(pipelines/hydra_internals.py lists what hev uses; install the Hydra "
                             "version pyproject.toml pins)")


def check_compatible() -> None:
    """Every internal of `USED` exists and takes our arguments; else one `HydraIncompatible`
    naming each symbol that fails and the installed Hydra version."""
    problems = [f"{u.module}.{u.name} {p} (used for {u.why})" for u in USED.values() if (p := _problem(u))]
    if problems:
        raise _error(problems)


@cache
def _checked() -> None:
    check_compatible()


def internal(key: str):
    """The object `USED[key]` names, after `check_compatible` (once per process)."""
    _checked()
    use = USED[key]
    obj = importlib.import_module(use.module)
    for part in use.name.split("."):
        obj = getattr(obj, part)
    return obj


def create_app(task_name: str, conf_dir: str):
    """The Hydra app of a single run on the configs in `conf_dir` (what `@hydra.main` makes)."""
    search_path = internal("create_config_search_path")(conf_dir)
    return internal("create_main_hydra2")(task_name=task_name, config_search_path=search_path)


def compose_run_config(app, config_name: str, overrides: list[str]) -> DictConfig:
    """The config of a single run, with its `hydra` node and logging set up, as `Hydra.run`."""
    return app.compose_config(config_name, overrides, run_mode=RunMode.RUN, with_log_configuration=True)


def run_and_report(func):
    """`func()` under Hydra's error report (what `@hydra.main` prints for an exception)."""
    return internal("run_and_report")(func)


def run_job(app, cfg: DictConfig, task_function, config_name: str):
    """`Hydra.run` after its composition: the run callbacks around `run_job`; returns the task's
    return value (raises its exception, as `Hydra.run` does)."""
    callbacks = internal("callbacks")(cfg)
    callbacks.on_run_start(config=cfg, config_name=config_name)
    context = internal("hydra_context")(config_loader=app.config_loader, callbacks=callbacks)
    ret = internal("run_job")(hydra_context=context, task_function=task_function, config=cfg,
                              job_dir_key="hydra.run.dir", job_subdir_key=None, configure_logging=True)
    callbacks.on_run_end(config=cfg, config_name=config_name, job_return=ret)
    return ret.return_value
