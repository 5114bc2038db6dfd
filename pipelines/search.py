"""`hydra/sweeper=optuna`: a Hydra Sweeper on the current Optuna (optional extra `[search]`;
docs/train.md, "Hyper-parameter search"). hydra-optuna-sweeper 1.2/1.3 pins optuna<3, which does
not install beside this project's SQLAlchemy 2; this is the part of it hev needs.

The search space is Hydra's sweep grammar, in `hydra.sweeper.params` or on the command line:
`interval(a,b)` (float), `tag(log,interval(a,b))`, `tag(int,interval(a,b))`, `choice(...)`,
`range(...)` and `a,b,c` (categorical); every other override is passed to each trial. Trials run
in batches of `n_jobs` through the configured launcher (joblib, submitit, Ray: whatever it is),
each one job of the sweep, so its MLflow run is a child of the sweep's parent run. The objective is
the summary key `optimized_metric` the job returns (`hevems_cli.search.metric_value`). The study
lives in `storage` (default: optuna.db next to the MLflow store) under a name derived from the
search's own arguments, so the same command run again continues it: `n_trials` is the study's
total; trials left RUNNING by an interrupted invocation are failed and their parameters re-queued.
"""

from __future__ import annotations

import hashlib
import logging
import math
from pathlib import Path
from typing import Any

from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import ChoiceSweep, IntervalSweep, RangeSweep
from hydra.plugins.sweeper import Sweeper
from omegaconf import DictConfig, OmegaConf

from hevems_cli.errors import HevError
from hevems_cli.search import default_storage, metric_direction, metric_value
from hevems_cli.tracking import tracking_uri

log = logging.getLogger("hev")


def _distribution(override):
    """An Optuna distribution for one sweep override (raises HevError for an unsupported one)."""
    import optuna.distributions as od

    value = override.value()
    if isinstance(value, IntervalSweep):
        tags = set(value.tags or ())
        if "int" in tags:
            return od.IntDistribution(int(value.start), int(value.end), log="log" in tags)
        return od.FloatDistribution(float(value.start), float(value.end), log="log" in tags)
    if isinstance(value, (ChoiceSweep, RangeSweep)) or override.is_discrete_sweep():
        return od.CategoricalDistribution(list(override.sweep_string_iterator()))
    raise HevError(f"hydra.sweeper: cannot search {override.input_line} (use interval, choice, range or a,b,c)")


def split_space(overrides) -> tuple[dict, list[str]]:
    """(key -> distribution of every sweep override, the other overrides as given)."""
    space, fixed = {}, []
    for o in overrides:
        if o.is_sweep_override():
            space[o.get_key_element()] = _distribution(o)
        else:
            fixed.append(o.input_line)
    return space, fixed


def study_name(stage: str, fixed: list[str], space: dict, metric: str) -> str:
    """The same search (overrides, space, objective) always names the same study."""
    text = "\n".join([metric, *sorted(fixed), *(f"{k}={v!r}" for k, v in sorted(space.items()))])
    return f"hev-{stage}-{hashlib.sha256(text.encode()).hexdigest()[:12]}"


class OptunaSearch(Sweeper):
    def __init__(self, n_trials: int = 20, n_jobs: int = 2, direction: str | None = None,
                 storage: str | None = None, study_name: str | None = None, seed: int = 0,
                 n_startup_trials: int = 5, params: dict[str, str] | None = None) -> None:
        self.n_trials, self.n_jobs, self.direction = int(n_trials), max(1, int(n_jobs)), direction
        self.storage, self.name, self.seed, self.startup = storage, study_name, int(seed), int(n_startup_trials)
        self.params = dict(params or {})
        self.config = self.launcher = self.hydra_context = None

    def setup(self, *, hydra_context, task_function, config: DictConfig) -> None:
        from hydra.core.plugins import Plugins

        self.hydra_context, self.config = hydra_context, config
        self.launcher = Plugins.instance().instantiate_launcher(hydra_context=hydra_context,
                                                                task_function=task_function, config=config)

    def _study(self, space: dict, fixed: list[str], metric: str):
        import optuna

        stage = str(self.config.hydra.job.name)
        tcfg = self.config.get("tracking")
        storage = self.storage or default_storage(tracking_uri(tcfg.uri if tcfg is not None else None))
        name = self.name or study_name(stage, fixed, space, metric)
        sampler = optuna.samplers.TPESampler(seed=self.seed, n_startup_trials=self.startup)
        study = optuna.create_study(study_name=name, storage=storage, load_if_exists=True, sampler=sampler,
                                    direction=metric_direction(metric, self.direction))
        for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
            study.tell(t.number, state=optuna.trial.TrialState.FAIL)  # left by an interrupted invocation
            study.enqueue_trial(t.params, skip_if_exists=False)
        return study, storage, name

    def sweep(self, arguments: list[str]) -> Any:
        try:
            import optuna  # noqa: F401  (the optional extra)
        except ImportError as exc:
            raise HevError('hydra/sweeper=optuna needs optuna: pip install -e ".[search]"') from exc
        metric = self.config.get("optimized_metric")
        if not metric:
            raise HevError("hydra/sweeper=optuna needs optimized_metric=KEY (e.g. held_out.median_cost_total)")
        parser = OverridesParser.create(config_loader=self.hydra_context.config_loader)
        overrides = parser.parse_overrides([*(f"{k}={v}" for k, v in self.params.items()), *arguments])
        space, fixed = split_space(overrides)
        if not space:
            raise HevError("hydra/sweeper=optuna: no search space (hydra.sweeper.params or KEY=interval(a,b) ...)")
        study, storage, name = self._study(space, fixed, metric)
        sweep_dir = Path(self.config.hydra.sweep.dir)
        sweep_dir.mkdir(parents=True, exist_ok=True)
        OmegaConf.save(self.config, sweep_dir / "multirun.yaml")
        done = counted(study)
        print(f"hev search: study {name} in {storage}: {done} of {self.n_trials} trials done; "
              f"{metric} ({study.direction.name.lower()}) over {', '.join(space)}")
        returns = []
        while done < self.n_trials:
            trials = [study.ask(space) for _ in range(min(self.n_jobs, self.n_trials - done))]
            batch = [[*fixed, *(f"{k}={v}" for k, v in t.params.items())] for t in trials]
            results = self.launcher.launch(batch, initial_job_idx=trials[0].number)
            for trial, ret in zip(trials, results, strict=True):
                self._tell(study, trial, ret, metric)
            returns.append(results)
            done = counted(study)
        self._report(study, storage, name, metric, sweep_dir)
        return returns

    def _tell(self, study, trial, ret, metric: str) -> None:
        import optuna

        summary = ret.return_value if ret.status.name == "COMPLETED" else None
        value = metric_value(summary, metric) if summary is not None else math.nan
        if summary is not None and summary.get("mlflow_run_id"):
            trial.set_user_attr("mlflow_run_id", summary["mlflow_run_id"])
        if math.isfinite(value):
            study.tell(trial, value)
        else:
            trial.set_user_attr("job_failed", True)
            study.tell(trial, state=optuna.trial.TrialState.FAIL)
        print(f"hev search: trial {trial.number} {trial.params}: {metric} = {value:.4g}")

    def _report(self, study, storage: str, name: str, metric: str, sweep_dir: Path) -> None:
        try:
            best = study.best_trial
        except ValueError:  # no trial completed
            print(f"hev search: study {name}: no trial completed")
            return
        out = {"study_name": name, "storage": storage, "optimized_metric": metric,
               "direction": study.direction.name.lower(), "trials": len(study.trials), "best_trial": best.number,
               "best_value": best.value, "best_params": best.params,
               "best_mlflow_run_id": best.user_attrs.get("mlflow_run_id")}
        OmegaConf.save(OmegaConf.create(out), sweep_dir / "optimization_results.yaml")
        print(f"hev search: best trial {best.number}: {metric} = {best.value:.4g} with {best.params} "
              f"(run {out['best_mlflow_run_id']}); {sweep_dir / 'optimization_results.yaml'}")


def counted(study) -> int:
    """Trials that count towards n_trials: completed, pruned, or failed by their job (not those an
    interrupted invocation left, which are re-queued)."""
    import optuna

    states = optuna.trial.TrialState
    return sum(1 for t in study.get_trials(deepcopy=False)
               if t.state in (states.COMPLETE, states.PRUNED)
               or (t.state == states.FAIL and t.user_attrs.get("job_failed")))
