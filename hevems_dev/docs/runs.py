"""The `hev` commands behind the blocks, run as a user types them, in a scratch folder.

Each command runs once per `python -m hevems_dev.docs` call (`Runs.hev` memoises by its arguments), so blocks that
quote the same run share it. Shipped data are found as in any working directory (a relative
`data/...` that is not there is the shipped file); the scratch folder is removed at the end.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from hevems_cli.bench import cpu_name
from hevems_cli.errors import HevError

# what every stage command of a fast block adds: no MLflow store, no figures, no progress bars
# (they do not change a figure, and they are most of a short stage's time)
UNTRACKED = ("tracking.enabled=false",)


# arguments that only place outputs in the scratch folder: not part of the command a reader types
SCRATCH_ONLY = ("hydra.sweep.dir=", "hydra.run.dir=", "hydra/launcher=basic")


def hev_executable() -> list[str]:
    """The `hev` console script of this interpreter's environment (else the module)."""
    exe = Path(sys.executable).with_name("hev")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "hevems_cli.cli"]


@dataclass
class Finished:
    """One command's outcome: its exit code, output and the folder it ran in."""

    args: tuple[str, ...]
    returncode: int
    stdout: str
    stderr: str
    cwd: Path

    @property
    def command(self) -> str:
        """The command as a reader types it (the scratch output folders left out)."""
        shown = [a for a in self.args if not a.startswith(SCRATCH_ONLY)]
        return shlex.join(["hev", *shown])

    def first_error_line(self) -> str:
        lines = [ln for ln in self.stderr.splitlines() if ln.strip()]
        return lines[0] if lines else ""


@dataclass
class Runs:
    """Scratch folder, memoised `hev` runs, and the stamp of this machine and commit."""

    root: Path  # the repository whose docs are regenerated
    quick: bool = False  # slow blocks: the `--quick` variant of a benchmark
    from_dir: Path | None = None  # demo block: an existing `hev demo` (or eval) output folder
    _scratch: tempfile.TemporaryDirectory | None = None
    _done: dict[tuple[str, ...], Finished] = field(default_factory=dict)

    @property
    def scratch(self) -> Path:
        if self._scratch is None:
            self._scratch = tempfile.TemporaryDirectory(prefix="hev-docs-")
        return Path(self._scratch.name)

    def close(self) -> None:
        if self._scratch is not None:
            self._scratch.cleanup()
            self._scratch = None

    def hev(self, *args: str, timeout_s: float = 3600.0, check: bool = True, in_root: bool = False) -> Finished:
        """Run `hev ARGS` in the scratch folder (`in_root`: in the repository, for the benchmarks'
        caches under .hev_cache/) once per distinct ARGS; `check`: a non-zero exit is an error
        quoting the command and its last error line."""
        if args not in self._done:
            env = {**os.environ, "HEV_NO_PROGRESS": "1"}
            cwd = self.root if in_root else self.scratch
            try:
                res = subprocess.run([*hev_executable(), *args], cwd=cwd, env=env, text=True,
                                     capture_output=True, timeout=timeout_s)
            except subprocess.TimeoutExpired as exc:
                raise HevError(f"`{shlex.join(['hev', *args])}` ran past {timeout_s:.0f} s") from exc
            self._done[args] = Finished(args, res.returncode, res.stdout, res.stderr, cwd)
        done = self._done[args]
        if check and done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise HevError(f"`{done.command}` failed (exit {done.returncode}): {last}")
        return done

    def summary(self, folder: str | Path) -> dict:
        path = self.scratch / folder / "summary.json"
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise HevError(f"{path}: no readable summary.json ({exc})") from exc

    def stamp(self) -> str:
        """'on MACHINE, DATE, commit SHA' for the caption of a slow block."""
        return f"on {cpu_name()}, {time.strftime('%Y-%m-%d')}, commit {git_commit(self.root)}"


def git_commit(root: Path) -> str:
    """HEAD's short hash, '+changes' when tracked files differ from it; 'unknown' outside git."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                             text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", ".", ":!*.md"], cwd=root).returncode
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha + ("+changes" if dirty else "")
