"""The reproduce plan: a list of steps, each one `hev` stage call (a Hydra multirun over its jobs).

A job is one output folder (one train run, one eval on one cycle); its hash covers the stage, the
arguments that make it and the hashes of the jobs it reads (an eval's policies), so a changed
budget re-runs the trainings and every evaluation downstream of them. A finished job leaves
`step.json` (hash, arguments) beside the stage's `summary.json`; a job with both, hash matching, is
skipped when the plan runs again (`pending`). Nothing here runs anything: `pipelines/reproduce.py`
does.
"""

from __future__ import annotations

import hashlib
import itertools
import json
from dataclasses import dataclass, field
from pathlib import Path

STEP_FILE = "step.json"


@dataclass(frozen=True)
class Axis:
    """One swept override: `key=v1,v2,...`; a job's folder name part is `prefix + value`; `interp`
    is the same name as Hydra writes it (`hydra.sweep.subdir`)."""

    key: str
    values: tuple
    prefix: str = ""
    interp: str = ""

    def part(self, value) -> str:
        return f"{self.prefix}{value}"

    def template(self) -> str:
        return f"{self.prefix}{self.interp}"


@dataclass
class Job:
    name: str  # folder name under the step's folder
    dir: Path
    values: dict  # axis key -> value
    est_s: float
    hash: str = ""
    labels: dict = field(default_factory=dict)  # what the collection needs: agent, seed, budget, variant...


@dataclass
class Step:
    name: str
    stage: str  # the `hev` subcommand
    args: list[str]  # shared overrides of every job (the sweep dir excluded)
    axes: list[Axis]
    dir: Path
    part: str  # which part of the report: dp, train, eval, ablation, sensitivity, multi_trip, peers
    labels: dict = field(default_factory=dict)  # labels shared by every job
    job_labels: dict = field(default_factory=dict)  # job name -> extra labels
    upstream: list[str] = field(default_factory=list)  # names of the steps whose jobs this one reads
    est_job_s: dict = field(default_factory=dict)  # job name -> estimated seconds (default est_default_s)
    est_default_s: float = 0.0
    process_s: float = 0.0  # the multirun's own start-up
    parallel: int = 1
    command: list[str] | None = None  # a non-Hydra command (peers): run as given, one job
    # what else decides the jobs' outputs besides their arguments (an eval's methods): in the hash
    # when given, so a job made without it runs again
    salt: dict = field(default_factory=dict)
    jobs: list[Job] = field(default_factory=list)

    def build_jobs(self) -> None:
        self.jobs = []
        for combo in itertools.product(*(a.values for a in self.axes)):
            values = {a.key: v for a, v in zip(self.axes, combo, strict=True)}
            name = "_".join(a.part(v) for a, v in zip(self.axes, combo, strict=True)) or "run"
            labels = {**self.labels, **self.job_labels.get(name, {})}
            self.jobs.append(Job(name, self.dir / name, values, self.est_job_s.get(name, self.est_default_s),
                                 labels=labels))

    def estimate_s(self, jobs: list[Job] | None = None) -> float:
        jobs = self.jobs if jobs is None else jobs
        if not jobs:
            return 0.0
        return self.process_s + sum(j.est_s for j in jobs) / max(1, min(self.parallel, len(jobs)))


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def assign_hashes(steps: list[Step]) -> None:
    """Each job's hash: its stage, arguments, own axis values, every upstream job's hash and the
    step's salt (when it has one)."""
    by_name = {s.name: s for s in steps}
    for s in steps:
        up = sorted(j.hash for u in s.upstream for j in by_name[u].jobs)
        for j in s.jobs:
            content = {"stage": s.stage, "args": s.args, "command": s.command, "values": j.values, "upstream": up}
            if s.salt:
                content["salt"] = s.salt
            j.hash = _digest(content)


def is_done(job: Job) -> bool:
    """The stage wrote summary.json and the orchestrator step.json with this job's hash."""
    try:
        rec = json.loads((job.dir / STEP_FILE).read_text())
    except (OSError, ValueError):
        return False
    return rec.get("hash") == job.hash and (job.dir / "summary.json").exists()


def pending(step: Step) -> list[Job]:
    return [j for j in step.jobs if not is_done(j)]


def head_commit() -> str:
    """The short commit of the working tree's HEAD ("" outside a git checkout)."""
    import subprocess

    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def conf_digest(root: Path | None = None) -> str:
    """A digest of every YAML file under `root` (default conf/): names and contents. Not the reproduce
    profiles (reproduce.yaml, reproduce/): what they decide reaches a job only through its arguments,
    which its hash already covers."""
    if root is None:
        from hevems_cli.paths import CONF_DIR as root
    h = hashlib.sha256()
    for f in sorted(Path(root).rglob("*.yaml")):
        rel = f.relative_to(root).parts
        if rel[0] in ("reproduce.yaml", "reproduce"):
            continue
        h.update(f.relative_to(root).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def mark_done(job: Job, step: Step, wall_s: float, commit: str = "", conf: str = "") -> None:
    """Record `job` as finished: its hash (what a re-run compares), the commit it ran at and the
    digest of conf/ it ran with (`conf_digest`)."""
    from hevems_cli.io import write_json_atomic  # lazy: pandas (the plan itself needs none)

    write_json_atomic(job.dir / STEP_FILE, {"hash": job.hash, "stage": step.stage, "args": step.args,
                                            "values": job.values, "labels": job.labels, "step_wall_s": wall_s,
                                            "commit": commit, "conf_digest": conf})


def ran_with_other_conf(step: Step, digest: str) -> list[str]:
    """The finished jobs of `step` recorded with a conf/ digest other than `digest`. The job hash
    covers the arguments, not the files they compose, so such a job is skipped although its
    configuration may differ (jobs recorded before the digest was: not counted)."""
    out = []
    for job in step.jobs:
        try:
            rec = json.loads((job.dir / STEP_FILE).read_text())
        except (OSError, ValueError):
            continue
        if rec.get("conf_digest") and rec["conf_digest"] != digest:
            out.append(job.name)
    return out


def job_commits(steps: list[Step]) -> dict[str, int]:
    """Commit -> number of finished jobs of `steps` that ran at it ("" for jobs recorded without one)."""
    out: dict[str, int] = {}
    for step in steps:
        for job in step.jobs:
            f = job.dir / STEP_FILE
            if f.exists():
                c = json.loads(f.read_text()).get("commit", "")
                out[c] = out.get(c, 0) + 1
    return out


def sweep_groups(step: Step, jobs: list[Job]) -> list[list[Job]]:
    """The pending jobs as multiruns that re-run no finished job: with two axes, the first axis's
    values that miss the same set of second-axis values go together (a product each)."""
    if len(step.axes) <= 1:
        return [jobs] if jobs else []
    first = step.axes[0].key
    rest = {}
    for j in jobs:
        rest.setdefault(j.values[first], []).append(j)
    groups: dict[tuple, list[Job]] = {}
    for _, js in rest.items():
        key = tuple(sorted(json.dumps([j.values[a.key] for a in step.axes[1:]], default=str) for j in js))
        groups.setdefault(key, []).extend(js)
    return list(groups.values())


def sweep_args(step: Step, jobs: list[Job]) -> list[str]:
    """`hev STAGE -m ARGS AXES hydra.sweep.dir=... hydra.sweep.subdir=...` for one group of jobs."""
    axes = []
    for a in step.axes:
        vals = list(dict.fromkeys(j.values[a.key] for j in jobs))
        axes.append(f"{a.key}={','.join(str(v) for v in vals)}")
    subdir = "_".join(a.template() for a in step.axes)
    return [step.stage, "-m", *step.args, *axes, f"hydra.sweep.dir={step.dir}", f"hydra.sweep.subdir={subdir}"]


def format_plan(steps: list[Step]) -> list[str]:
    """One line per step: name, jobs (pending of all), estimated seconds; then the total."""
    lines, total = [], 0.0
    for i, s in enumerate(steps, 1):
        todo = pending(s)
        est = s.estimate_s(todo)
        total += est
        state = "done" if not todo else f"{len(todo)}/{len(s.jobs)} to run"
        lines.append(f"  {i:>2}. {s.name:<28} {len(s.jobs):>3} job(s), {state:<14} est {fmt_s(est):>8}")
    lines.append(f"  estimated total: {fmt_s(total)}")
    return lines


def fmt_s(s: float) -> str:
    s = max(0.0, float(s))
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        return f"{s / 60:.1f} min"
    return f"{s / 3600:.2f} h"
