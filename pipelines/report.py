"""`hev report [eval_dir=DIR | run_id=ID] [out=DIR]`: rebuild report.md of an eval run.

- `eval_dir=DIR`: from DIR/summary.json and the figures beside it; report.md is rewritten in DIR.
- `run_id=ID`: an eval run in the tracking store. Without `out`, the run's output folder when it is
  still on this machine; otherwise (or with `out=DIR`) its stored artifacts (summary.json and the
  `report/` folder) are downloaded into `out` (default `reports/ID`) and the report built there.
- neither: the latest FINISHED eval run in the store.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

from hevems_cli.errors import HevError
from hevems_cli.evaluation.report import text_table, write_report
from hevems_cli.tracking import client, resolve_run

KEYS = ("eval_dir", "run_id", "out")


def parse(args: list[str]) -> dict[str, str]:
    opts: dict[str, str] = {}
    for a in args:
        key, eq, val = a.partition("=")
        if not eq or key not in KEYS or not val:
            raise HevError(f"unknown argument '{a}' (use {', '.join(k + '=...' for k in KEYS)})")
        opts[key] = val
    if "eval_dir" in opts and "run_id" in opts:
        raise HevError("give eval_dir=... or run_id=..., not both")
    return opts


def _load_summary(folder: Path) -> dict:
    f = folder / "summary.json"
    try:
        s = json.loads(f.read_text())
    except FileNotFoundError as exc:
        raise HevError(f"{folder}: no summary.json (is it an eval output folder?)") from exc
    except ValueError as exc:
        raise HevError(f"{f}: not valid JSON ({exc})") from exc
    if not isinstance(s, dict) or "methods" not in s or "dp" not in s.get("methods", {}):
        raise HevError(f"{f}: not an eval summary (no 'methods' with 'dp')")
    return s


def _eval_run(store, run_id: str | None):
    """The eval run named (or the latest FINISHED one) in the tracking store."""
    if run_id is None:
        exp = store.get_experiment_by_name("hev-eval")
        runs = [] if exp is None else store.search_runs(
            [exp.experiment_id], filter_string="attributes.status = 'FINISHED'",
            order_by=["attributes.start_time DESC"], max_results=1)
        if not runs:
            raise HevError(f"no finished eval run in the tracking store {store.tracking_uri}")
        run = runs[0]
    else:
        try:
            run = store.get_run(run_id)
        except Exception as exc:  # MlflowException for an unknown id
            raise HevError(f"run_id: no run '{run_id}' in the tracking store {store.tracking_uri}") from exc
    if run.data.tags.get("hev.stage") != "eval":
        raise HevError(f"run_id: run '{run.info.run_id}' is not an eval run")
    return run


def _from_store(run_id: str | None, out: str | None) -> Path:
    """The folder to build the report in: the run's output folder when it is still here (and no
    `out`), else `out` (default reports/RUN_ID) with the run's summary and figures copied in."""
    store = client()
    run = _eval_run(store, run_id)
    rid = run.info.run_id
    try:
        summary = resolve_run(rid, "summary.json", store.tracking_uri)
        if out is None and summary.parent == Path(run.data.tags.get("hev.output_dir", "")):
            return summary.parent  # the run's own output folder
        figures = resolve_run(rid, "report", store.tracking_uri)
    except HevError as exc:  # missing artifacts of a failed/foreign run
        raise HevError(f"run '{rid}': stored artifacts incomplete ({exc})") from exc
    dest = Path(out) if out else Path("reports") / rid
    dest.mkdir(parents=True, exist_ok=True)
    for f in [summary, *(f for f in figures.iterdir() if f.suffix == ".png")]:
        if f.resolve() != (dest / f.name).resolve():  # out= may be the run's own folder
            shutil.copyfile(f, dest / f.name)
    return dest


def build(opts: dict[str, str]) -> Path:
    if "eval_dir" in opts:
        folder = Path(opts["eval_dir"])
        if not folder.is_dir():
            raise HevError(f"eval_dir: no such folder '{folder}'")
        summary = _load_summary(folder)
        if "out" in opts:
            dest = Path(opts["out"])
            dest.mkdir(parents=True, exist_ok=True)
            for f in summary.get("figures", []):
                if (folder / f).exists():
                    shutil.copyfile(folder / f, dest / f)
            shutil.copyfile(folder / "summary.json", dest / "summary.json")
            folder = dest
    else:
        folder = _from_store(opts.get("run_id"), opts.get("out"))
        summary = _load_summary(folder)
    path = write_report(summary, folder)
    print(text_table(summary))
    print(f"hev report: wrote {path}")
    return path


def cli(args: list[str]) -> None:
    try:
        build(parse(list(args)))
    except HevError as exc:
        print(f"hev report: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from exc
