"""`hev ingest`: field logs -> validated 1 s Parquet trips and a catalog (docs/ingest.md).

`source=all` (the default) ingests every source in `ingest.all_sources` on its shipped logs;
`source=NAME input=FILE_OR_DIR` one source on any file or folder. A bad file is quarantined and
the batch goes on (`ingest.strict=true`: the first bad file stops the run, exit code 2). The work
is the library's (hevems_cli.ingest.batch); this stage adds the run's artefacts and tracking.
"""

from __future__ import annotations

import time
from pathlib import Path

from hevems_cli.catalog import QUARANTINE
from hevems_cli.configs.ingest import IngestConfig
from hevems_cli.errors import InputError
from hevems_cli.ingest.batch import run_ingest
from hevems_cli.ingest.plots import plot_catalog
from hevems_cli.io import sha256_json, write_json_atomic
from hevems_cli.tracking import StageRun


def run(cfg: IngestConfig, out_dir: Path, run: StageRun) -> dict:
    t0 = time.perf_counter()
    res = run_ingest(cfg)
    write_json_atomic(out_dir / "report.json", res.reports)
    run.log_artifact(out_dir / "report.json")
    run.log_artifact(res.store.root / QUARANTINE)
    run.input_hash("files", sha256_json(sorted((r["file"], r["sha256"]) for r in res.reports)))
    if cfg.ingest.plots and len(res.store.catalog):
        run.log_artifact(plot_catalog(res.store.catalog, out_dir / "trips.png"), "plots")
    lines = res.lines()
    for line in lines[:-1]:  # the rejected files
        print(line)
    if res.strict_error is not None:
        raise InputError(f"strict mode: {res.strict_error}")
    print(lines[-1])
    return res.summary(time.perf_counter() - t0)
