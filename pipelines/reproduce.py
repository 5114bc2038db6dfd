"""`hev experiment reproduce [--quick | --profile NAME] [--out DIR] [KEY=VALUE ...]` (make reproduce,
make reproduce-quick): the seed's experiments end to end (issue 11).

The plan (`hevems_cli.reproduce.build`) is printed with each step's estimated time before anything
runs; each step is one `hev` subprocess (a Hydra multirun over agents x seeds, cycles or variants),
its output in OUT/logs/STEP.log, one progress line per step with the time left. A job already
finished with the same arguments is skipped: after a kill, the same command resumes (a skipped job
that ran with other conf/ files, by `plan.conf_digest`, is named in a warning). At the end
`hevems_cli.reproduce.collect` reads every summary.json and `hevems_cli.reproduce.report` writes
OUT/results.json, OUT/results.md and OUT/figures/ (and docs/results.md for the full profile).
Everything printed also goes to OUT/reproduce.log (safe under nohup).
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from hevems_cli.errors import HevError
from hevems_cli.reproduce import plan as reproduce_plan
from hevems_cli.reproduce.build import build_plan
from hevems_cli.reproduce.profile import load_profile

HEARTBEAT_S = 60.0


class StepFailed(RuntimeError):
    pass


class Log:
    """print() and append to OUT/reproduce.log, line by line (a kill loses nothing written)."""

    def __init__(self, path: Path):
        path.parent.mkdir(parents=True, exist_ok=True)
        self.f = path.open("a", buffering=1)

    def __call__(self, msg: str = "") -> None:
        print(msg, flush=True)
        self.f.write(msg + "\n")

    def close(self) -> None:
        self.f.close()


def _hev() -> list[str]:
    exe = Path(sys.executable).with_name("hev")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "hevems_cli.cli"]


def _env(out: Path) -> dict:
    env = {**os.environ, "HEV_NO_PROGRESS": "1"}  # the stages' own bars would flood the step logs
    env.setdefault("MLFLOW_TRACKING_URI", f"sqlite:///{(out / 'mlflow.db').resolve()}")
    return env


def _heartbeat(step: reproduce_plan.Step, est_s: float, t0: float, stop: threading.Event, log) -> None:
    while not stop.wait(HEARTBEAT_S):
        log(f"      ... {step.name}: {reproduce_plan.fmt_s(time.perf_counter() - t0)} of est {reproduce_plan.fmt_s(est_s)}")


def _stop(proc: subprocess.Popen) -> None:
    """The stage and its sweep workers: its own process group, TERM, then KILL after 20 s (a joblib
    sweep whose workers died can hang on TERM)."""
    for sig, wait_s in ((signal.SIGTERM, 20.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(wait_s)
            return
        except subprocess.TimeoutExpired:
            continue


def _run_command(cmd: list[str], logfile: Path, env: dict) -> int:
    """One stage call, output appended to `logfile`; the stage is stopped with this process (a kill
    of `hev experiment reproduce` must not leave a sweep running: the next run resumes it)."""
    logfile.parent.mkdir(parents=True, exist_ok=True)
    with logfile.open("a") as f:
        f.write(f"\n$ {shlex.join(cmd)}\n")
        f.flush()
        proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        try:
            return proc.wait()
        finally:
            if proc.poll() is None:
                _stop(proc)


def _terminate_on_sigterm() -> None:
    """SIGTERM (kill, a job scheduler) unwinds like Ctrl-C, so the running stage is stopped too."""
    def handler(signum, frame):
        raise KeyboardInterrupt

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, handler)


def _clear_stale(jobs: list[reproduce_plan.Job]) -> None:
    """A pending job's old summary.json must not pass for this run's if the stage fails."""
    for j in jobs:
        for name in ("summary.json", reproduce_plan.STEP_FILE):
            (j.dir / name).unlink(missing_ok=True)


def run_step(step: reproduce_plan.Step, out: Path, env: dict, log, progress: bool) -> float:
    todo = reproduce_plan.pending(step)
    t0 = time.perf_counter()
    _clear_stale(todo)
    logfile = out / "logs" / f"{step.name}.log"
    stop = threading.Event()
    if progress:
        threading.Thread(target=_heartbeat, args=(step, step.estimate_s(todo), t0, stop, log), daemon=True).start()
    try:
        if step.command is not None:
            cmd = step.command if step.command[0] == sys.executable else [*_hev(), *step.command]
            step.dir.mkdir(parents=True, exist_ok=True)
            _run_command(cmd, logfile, env)
        else:
            for group in reproduce_plan.sweep_groups(step, todo):
                args = reproduce_plan.sweep_args(step, group)
                log(f"      $ hev {shlex.join(args)[:300]}{' ...' if len(shlex.join(args)) > 300 else ''}")
                _run_command([*_hev(), *args], logfile, env)
    finally:
        stop.set()
    wall = time.perf_counter() - t0
    missing = [j.name for j in todo if not (j.dir / "summary.json").exists()]
    commit, conf = reproduce_plan.head_commit(), reproduce_plan.conf_digest()  # once per step, not per job
    for j in todo:
        if j.name not in missing:
            reproduce_plan.mark_done(j, step, wall, commit, conf)
    if missing:
        raise StepFailed(f"step {step.name}: no summary.json for {', '.join(missing)} (see {logfile})")
    return wall


def run_plan(steps: list[reproduce_plan.Step], out: Path, log, progress: bool = True) -> dict:
    env = _env(out)
    t_all = time.perf_counter()
    est_left = sum(s.estimate_s(reproduce_plan.pending(s)) for s in steps)
    walls: dict[str, float] = {}
    conf = reproduce_plan.conf_digest()
    for i, s in enumerate(steps, 1):
        todo = reproduce_plan.pending(s)
        est = s.estimate_s(todo)
        if not todo:
            log(f"[{i}/{len(steps)}] {s.name}: done before, skipped ({len(s.jobs)} job(s))")
            other = reproduce_plan.ran_with_other_conf(s, conf)
            if other:
                log(f"      warning: {len(other)} of them ran with another conf/ (same arguments, so skipped): "
                    f"delete {s.dir} to run them with the current one")
            continue
        log(f"[{i}/{len(steps)}] {s.name}: {len(todo)} job(s), est {reproduce_plan.fmt_s(est)}")
        walls[s.name] = run_step(s, out, env, log, progress)
        est_left -= est
        elapsed = time.perf_counter() - t_all
        log(f"[{i}/{len(steps)}] {s.name}: {reproduce_plan.fmt_s(walls[s.name])} (est {reproduce_plan.fmt_s(est)}); elapsed "
            f"{reproduce_plan.fmt_s(elapsed)}, ETA {reproduce_plan.fmt_s(est_left)} left")
    return walls


def _parse(argv):
    ap = argparse.ArgumentParser(prog="hev experiment reproduce", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the quick profile (conf/reproduce/quick.yaml)")
    ap.add_argument("--profile", default=None, help="conf/reproduce/NAME.yaml (default: full)")
    ap.add_argument("--out", default=None, help="output folder (default: the profile's `out`)")
    ap.add_argument("--plan-only", action="store_true", help="print the plan and its estimate, run nothing")
    ap.add_argument("--docs", default=None, help="also write the results page here (default: docs/results.md "
                    "when the profile says write_docs)")
    ap.add_argument("overrides", nargs="*", help="profile keys, KEY=VALUE (e.g. seeds=[0])")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    a = _parse(argv)
    name = a.profile or ("quick" if a.quick else "full")
    try:
        cfg = load_profile(name, a.overrides)
        out = Path(a.out or cfg.out)
        steps, notes = build_plan(cfg, out)
    except HevError as exc:
        print(f"hev experiment reproduce: error: {exc}", file=sys.stderr)
        return 2
    log = Log(out / "reproduce.log")
    try:
        return _run(a, cfg, out, steps, notes, log)
    finally:
        log.close()


def _run(a, cfg, out: Path, steps: list[reproduce_plan.Step], notes: list[str], log) -> int:
    progress = os.environ.get("HEV_NO_PROGRESS", "") in ("", "0")
    log(f"hev experiment reproduce: profile {cfg.name}, output {out} ({time.strftime('%Y-%m-%d %H:%M:%S %Z')})")
    log("plan (a job already finished with the same arguments is skipped):")
    for line in reproduce_plan.format_plan(steps):
        log(line)
    for n in notes:
        log(f"  note: {n}")
    if a.plan_only:
        return 0
    t0 = time.perf_counter()
    _terminate_on_sigterm()
    try:
        walls = run_plan(steps, out, log, progress)
    except StepFailed as exc:
        log(f"hev experiment reproduce: {exc}; run the same command again to resume")
        return 1
    except KeyboardInterrupt:
        log("hev experiment reproduce: interrupted; run the same command again to resume")
        return 130
    from hevems_cli.reproduce import report  # lazy: matplotlib, pandas

    docs = Path(a.docs) if a.docs else (Path("docs/results.md") if cfg.write_docs else None)
    written = report.write_all(cfg, steps, notes, out, time.perf_counter() - t0, walls, docs, log)
    for p in written:
        log(f"wrote {p}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
