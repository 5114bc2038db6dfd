"""The glue between the CLI, Hydra and a pipeline module (the stage layer's runner).

`hev STAGE ARGS...` -> `run_hydra(STAGE, ARGS)` -> `@hydra.main(config_name=STAGE)` ->
`StageTask(STAGE)(cfg)`, which types the config, opens the MLflow run, calls
`hevems_pipelines.STAGE.run(cfg, out_dir, run) -> summary`, writes `summary.json` atomically and logs it.

- Bad input (`HevError`, an unusable output path, a config typo, also under `-m`): one line
  `hev STAGE: error: ...`, the run FAILED, exit code 2.
- A multirun goes on past a failed job; at the end it says how many failed and exits 1.
- SIGTERM/SIGINT raise `hevems_cli.errors.StageInterrupted` in the stage (so it can checkpoint);
  the run is marked KILLED and the process exits 128 + signal number.
"""

from __future__ import annotations

import importlib
import logging
import os
import signal
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import hydra
from hydra import compose, initialize_config_dir, version
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf, open_dict

from hevems_cli import gc_start, interrupts, tracking
from hevems_cli.configs import register_configs
from hevems_cli.errors import HevError, StageInterrupted
from hevems_cli.io import write_json_atomic
from hevems_cli.paths import CONF_DIR
from hevems_cli.thread_env import thread_env_problem
from hevems_cli.tracking import liveness
from hevems_cli.tracking.sweep import JOB_STATUS, SweepOutcome  # conf/hydra/default.yaml names it here
from hevems_pipelines import hydra_internals

log = logging.getLogger("hev")
EXIT_BAD_INPUT = 2
EXIT_SWEEP_FAILED = 1
CHILD_GRACE_S = 7.0  # how long a sweep's jobs get to checkpoint after a forwarded SIGTERM/SIGINT
LAUNCHER_PID_ENV = "HEV_SWEEP_LAUNCHER_PID"  # set by the launcher, inherited by its job processes


def _fail(stage: str, msg: str, code: int = EXIT_BAD_INPUT) -> None:
    print(f"hev {stage}: error: {msg}", file=sys.stderr)
    sys.exit(code)


@contextmanager
def interruptible():
    """SIGTERM and SIGINT raise `StageInterrupted(signum)` inside the block (main thread only)."""

    def handler(signum, _frame):
        interrupts.deliver(signum)

    previous = {}
    for sig in (signal.SIGTERM, signal.SIGINT):
        try:
            previous[sig] = signal.signal(sig, handler)
        except ValueError:  # not the main thread (a threaded launcher): leave signals alone
            pass
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def _expected(exc: BaseException) -> bool:
    """Bad input or an unusable file: one line, not a traceback."""
    return isinstance(exc, HevError) or (isinstance(exc, OSError) and exc.filename is not None)


def _error_text(exc: BaseException) -> str:
    """One line for an expected failure: a HevError's text, an OSError's file and reason."""
    if isinstance(exc, OSError) and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror or exc}"
    return str(exc)


class StageTask:
    """The Hydra task function of one stage (a picklable object, for the joblib launcher)."""

    def __init__(self, stage: str, typed=None):
        self.stage = stage
        self.typed = typed  # the typed config `run_single` made already (None: type the job's cfg)
        self.made_in_pid = os.getpid()

    def __setstate__(self, state: dict) -> None:
        # unpickled in a launcher's job process (joblib's workers, submitit's), before the job
        # imports the stage's libraries: the collector pauses there too, until `_run` settles it
        # (not for a copy in the process that made the task, whose collector has settled)
        if state.get("made_in_pid") != os.getpid():
            gc_start.pause()
        self.__dict__.update(state)

    def __call__(self, cfg: DictConfig):
        try:
            return self._job(cfg)
        finally:
            gc_start.resume()  # a job that ended before `_run` settled the collector

    def _job(self, cfg: DictConfig):
        hc = HydraConfig.get()
        multirun = hc.mode == RunMode.MULTIRUN
        out_dir = Path(hc.runtime.output_dir)
        sweep_dir = Path(hc.sweep.dir) if multirun else None
        if multirun and _stopping_job_process():
            write_json_atomic(out_dir / JOB_STATUS, {"status": "KILLED", "error": "not started: the sweep was stopped"})
            return None
        try:
            with interruptible():
                summary = self._run(cfg, out_dir, sweep_dir)
        except StageInterrupted as exc:
            self._interrupted(exc, out_dir, sweep_dir, bool(cfg.tracking.enabled))
        except Exception as exc:
            if _expected(exc):
                return self._failed(hc, _error_text(exc), out_dir, multirun)
            if not multirun:
                raise
            log.exception("job failed")
            return self._failed(hc, f"{type(exc).__name__}: {exc}", out_dir, multirun)
        if multirun:
            write_json_atomic(out_dir / JOB_STATUS, {"status": "FINISHED"})
        print(f"hev {self.stage}: wrote {out_dir / 'summary.json'}")
        return summary

    def _run(self, cfg: DictConfig, out_dir: Path, sweep_dir: Path | None) -> dict:
        typed = self.typed if self.typed is not None else OmegaConf.to_object(cfg)
        module = importlib.import_module(f"hevems_pipelines.{self.stage}")
        t0 = time.perf_counter()
        with tracking.stage_run(self.stage, cfg, out_dir, sweep_dir) as run:
            gc_start.settle()  # the stage's module and its run's store are loaded (hevems_cli/gc_start.py)
            summary = dict(module.run(typed, out_dir, run))
            summary.setdefault("wall_s", time.perf_counter() - t0)
            summary["mlflow_run_id"] = run.run_id
            write_json_atomic(out_dir / "summary.json", summary)
            run.log_metrics(summary)
        return summary

    def _failed(self, hc, msg: str, out_dir: Path, multirun: bool) -> None:
        if not multirun:
            _fail(self.stage, msg)
        log.error("job failed: %s", msg)
        print(f"hev {self.stage}: job {hc.job.num} failed: {msg}", file=sys.stderr)
        try:
            write_json_atomic(out_dir / JOB_STATUS, {"status": "FAILED", "error": msg})
        except OSError:  # the output folder itself is the problem; SweepOutcome counts it anyway
            pass
        return None

    def _interrupted(self, exc: StageInterrupted, out_dir: Path, sweep_dir: Path | None, tracked: bool) -> None:
        if sweep_dir is not None:  # what the launcher waits for before it stops (`_stop_jobs`)
            try:
                write_json_atomic(out_dir / JOB_STATUS, {"status": "KILLED", "error": str(exc)})
            except OSError:
                pass
        if sweep_dir is not None and tracked:
            try:
                tracking.finish_parent(sweep_dir, "KILLED")
            except Exception as err:  # the store went away too: `hev runs --repair` fixes it later
                log.warning("could not mark the sweep's parent run KILLED: %s", err)
        marked = "; MLflow run marked KILLED" if tracked else ""
        print(f"hev {self.stage}: {exc}{marked}; outputs so far in {out_dir}", file=sys.stderr)
        sys.exit(exc.exit_code)


def _in_job_process() -> bool:
    """This is a job process of a process launcher (joblib, submitit_local), not the launcher."""
    launcher = os.environ.get(LAUNCHER_PID_ENV)
    return launcher is not None and launcher != str(os.getpid())


def _stopping_job_process() -> bool:
    """A job process that has had SIGTERM/SIGINT starts no further job of the sweep."""
    return _in_job_process() and interrupts.received()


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
    opts = next((i for i, p in enumerate(parts) if p.startswith("Available options")), None)
    if opts is not None:  # Hydra lists a group's options one per line: all of them, on one line
        end = next((j for j in range(opts + 1, len(parts)) if parts[j].startswith("Config search path")), len(parts))
        parts = [*parts[:opts], f"{parts[opts].rstrip(':')}: {', '.join(parts[opts + 1:end])}"]
    head = "; ".join(parts[-4:] if opts is not None else parts[:4]) or "invalid configuration"
    if key and key not in head:
        head = f"{head} (key: {key})"
    return " ".join(head.split())


def _compose(stage: str, overrides: list[str]) -> DictConfig:
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name=stage):
        return compose(config_name=stage, overrides=overrides, return_hydra_config=True)


def check_output_dir(key: str, path: str | Path) -> None:
    """`path` must be (or become) a folder we can write in; else one line naming `key`.

    Creates nothing: the run dir composed here has another timestamp than the one Hydra uses, so
    the check writes (and removes) a probe file in the nearest folder that already exists."""
    p = Path(path).absolute()
    existing = next(a for a in (p, *p.parents) if a.exists())
    if not existing.is_dir():
        what = "is a file" if existing == p else f"is under the file {existing}"
        raise HevError(f"{key}={path}: {what}, not a folder")
    probe = existing / f".hev_write_probe_{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise HevError(f"{key}={path}: cannot write in {existing} ({exc.strerror or exc})") from exc


def _check_paths(cfg: DictConfig, multirun: bool) -> None:
    """The folders this job will write: Hydra's output dir, and a stage's `output` if it has one."""
    if multirun:
        check_output_dir("hydra.sweep.dir", cfg.hydra.sweep.dir)
    else:
        check_output_dir("hydra.run.dir", cfg.hydra.run.dir)
    output = cfg.get("output")
    if isinstance(output, str) and output:
        check_output_dir("output", output)


def validate_overrides(stage: str, overrides: list[str], multirun: bool = False):
    """Compose and type the config once, so a typo fails in one line naming the key; check the
    output folders. Config errors and `HevError`s (the schemas' range checks) exit 2. Returns the
    typed config."""
    return _checked(stage, lambda: _compose(stage, overrides), multirun)[1]


def _checked(stage: str, composer, multirun: bool):
    """(composed cfg with its hydra node, typed config without it) from `composer()`, the output
    folders checked; a config error or a `HevError` is one line and exit 2."""
    try:
        cfg = composer()
        with open_dict(cfg):
            hydra_node = cfg.pop("hydra")
        typed = OmegaConf.to_object(cfg)
    except HevError as exc:
        _fail(stage, str(exc))
    except Exception as exc:  # Hydra/OmegaConf errors: composition, unknown key, wrong type
        _fail(stage, f"config: {_one_line(exc)}")
    with open_dict(cfg):
        cfg.hydra = hydra_node
    try:
        _check_paths(cfg, multirun)
    except HevError as exc:
        _fail(stage, str(exc))
    return cfg, typed


def check_tracking(stage: str, typed) -> None:
    """Probe the store once before any job starts (a dead server: seconds, not minutes)."""
    tcfg = getattr(typed, "tracking", None)
    if tcfg is None or not tcfg.enabled:
        return
    try:
        tracking.check_store(tcfg.uri)
    except HevError as exc:
        _fail(stage, str(exc))


def sweep_variants(args: list[str]) -> list[list[str]]:
    """One override list per value of each sweep (`key=a,b`), the other sweeps at their first value:
    every value is composed once without composing the whole product. glob() and interval()
    sweeps are left out (only the sweeper can expand them)."""
    parsed = OverridesParser.create().parse_overrides(args)
    first: list[str] = []
    sweeps: list[tuple[int, list[str]]] = []
    for o in parsed:
        key = o.get_key_element()
        if not o.is_sweep_override():
            first.append(o.input_line)
            continue
        values = _sweep_values(o)
        if not values:  # glob() / interval(): left to the sweeper, which expands them
            continue
        options = [f"{key}={v}" for v in values]
        sweeps.append((len(first), options))
        first.append(options[0])
    variants = [first]
    for i, options in sweeps:
        variants += [[*first[:i], opt, *first[i + 1:]] for opt in options[1:]]
    return variants


def _sweep_values(override) -> list[str] | None:
    try:
        return list(override.sweep_string_iterator())
    except Exception:  # interval() / glob() sweeps: only the sweeper can expand them
        return None


FLAGS_FOR_HYDRA = {"--cfg", "-c", "--help", "-h", "--hydra-help", "--info", "-i", "--resolve", "--package",
                   "-p", "--shell-completion", "-sc", "--config-dir", "-cd", "--config-name", "-cn",
                   "--config-path", "-cp", "--experimental-rerun"}
MULTIRUN_FLAGS = {"-m", "--multirun"}


def _flags(args: list[str]) -> set[str]:
    return {a.split("=", 1)[0] for a in args if a.startswith("-")}


def run_hydra(stage: str, args: list[str]) -> None:
    """Hand `args` (Hydra override grammar) to `@hydra.main` of `stage`; a plain single run (no
    flags) goes through `run_single` instead, which composes the config once."""
    flags = _flags(args)
    multirun = bool(flags & MULTIRUN_FLAGS)
    bad_threads = thread_env_problem()
    if bad_threads:  # numba would raise a traceback at its first parallel kernel
        _fail(stage, f"config: {bad_threads}")
    if not flags and run_single(stage, args):
        return
    register_configs()  # every schema: Hydra's own flags (--cfg, --help) and multirun jobs see them all
    if not flags & FLAGS_FOR_HYDRA:
        overrides = [a for a in args if not a.startswith("-")]
        try:
            variants = sweep_variants(overrides) if multirun else [overrides]
        except Exception as exc:  # Hydra's override grammar
            _fail(stage, f"config: {_one_line(exc)}")
        typed = [validate_overrides(stage, variant, multirun) for variant in variants]
        check_tracking(stage, typed[0])
    gc_start.settle()  # the launcher's process: its jobs settle their own (StageTask._run)
    sys.argv = [f"hev {stage}", *args]
    SweepOutcome.failed = None
    main = hydra.main(config_path=str(CONF_DIR), config_name=stage, version_base="1.3")(StageTask(stage))
    if not multirun:
        main()
        return
    _run_sweep(stage, main)
    if SweepOutcome.failed and SweepOutcome.failed[0]:
        sys.exit(EXIT_SWEEP_FAILED)


def run_single(stage: str, overrides: list[str]) -> bool:
    """One job, the config composed ONCE (what `Hydra.run` does, without `@hydra.main`'s run-mode
    probe and our separate check composition: each costs ~0.1 s of a 1.5 s `hev dp`), through
    Hydra's private API (`hevems_pipelines.hydra_internals`). False, with nothing run, when an override
    sets `hydra.mode`: the caller then goes through `@hydra.main`."""
    if any(o.lstrip("+~").startswith("hydra.mode") for o in overrides):
        return False
    register_configs((stage,))  # this stage's schema only: the others cost ~0.1 s and are not used
    version.setbase("1.3")
    app = hydra_internals.create_app(stage, str(CONF_DIR))
    try:
        # hydra.mode=RUN: what `@hydra.main` adds to a single run's overrides (.hydra/overrides.yaml)
        cfg, typed = _checked(stage, lambda: hydra_internals.compose_run_config(app, stage,
                                                                                [*overrides, "hydra.mode=RUN"]), False)
        check_tracking(stage, typed)
        sys.argv = [f"hev {stage}", *overrides]
        hydra_internals.run_and_report(lambda: hydra_internals.run_job(app, cfg, StageTask(stage, typed), stage))
        return True
    finally:
        GlobalHydra.instance().clear()


def _job_dirs(sweep_dir: Path | None) -> list[Path]:
    return sorted(p.parent for p in sweep_dir.rglob(".hydra") if p.is_dir()) if sweep_dir else []


def _stop_jobs(signum: int, wait_s: float = CHILD_GRACE_S) -> None:
    """Pass a signal on to the job processes at once (before the launcher's own exception makes
    joblib kill them), then wait until every started job has written its status (it checkpointed
    and closed its run KILLED) or no job process is left, at most `wait_s`. The resource trackers
    of multiprocessing/loky ignore the signal and are not waited for."""
    pids = liveness.job_pids()
    for pid in pids:
        try:
            os.kill(pid, signum)
        except ProcessLookupError:
            pass
    deadline = time.monotonic() + wait_s
    sweep_dir = SweepOutcome.sweep_dir
    while time.monotonic() < deadline:
        pending = [d for d in _job_dirs(sweep_dir) if not (d / JOB_STATUS).exists()]
        if not pending or not any(liveness.running(p) for p in pids):
            return
        time.sleep(0.1)


@contextmanager
def _sweep_interruptible():
    """`interruptible()` for the launcher's process: the first signal stops the jobs first."""

    def handler(signum, _frame):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # the jobs' own exits must not re-enter
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        _stop_jobs(signum)
        raise StageInterrupted(signum)

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}
    os.environ[LAUNCHER_PID_ENV] = str(os.getpid())
    try:
        yield
    finally:
        os.environ.pop(LAUNCHER_PID_ENV, None)
        for sig, old in previous.items():
            signal.signal(sig, old)


def _run_sweep(stage: str, main) -> None:
    """A multirun in the launcher's process: a SIGTERM/SIGINT here is passed on at once to the job
    processes of a process launcher (submitit_local, joblib), which checkpoint and mark their runs
    KILLED, and the launcher waits for them (`_stop_jobs`, seconds); a sweep that ends without
    Hydra's end-of-sweep callbacks (a job process killed, a launcher error) closes its parent run
    and its orphaned children instead of leaving them RUNNING."""
    status = "FAILED"
    try:
        with _sweep_interruptible():
            main()
        status = "FINISHED"
    except StageInterrupted as exc:
        status = "CLOSED"
        print(f"hev {stage}: sweep {exc}; its jobs checkpointed and stopped", file=sys.stderr)
        _close_sweep(stage, "KILLED")
        # everything is written and closed: skip the interpreter's teardown (joblib's executor and
        # torch took ~8 s of a loaded machine to shut down, the larger part of a stop)
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(exc.exit_code)
    except SystemExit as exc:  # a job of an in-process launcher interrupted (128 + signal), Hydra's error exit
        status = "KILLED" if isinstance(exc.code, int) and exc.code > 128 else "FAILED"
        raise
    finally:
        if status not in ("FINISHED", "CLOSED"):
            _close_sweep(stage, status)


def _close_sweep(stage: str, status: str) -> None:
    try:
        parent = tracking.close_abandoned_sweep(status)
    except Exception as err:  # the store went away too: `hev runs --repair` fixes it later
        log.warning("could not close the sweep's runs: %s", err)
        return
    if parent:
        print(f"hev sweep: parent run {parent} {status}", file=sys.stderr)
