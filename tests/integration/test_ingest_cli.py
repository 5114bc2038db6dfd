"""`hev ingest` through the CLI: defaults, MLflow logging, strict mode, bad config. The default run
goes through the real console script in its own process; the others run in this process
(tests/inprocess.py: their outputs are checked, not the process)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pandas as pd
import pytest

from hevems_cli.ingest.synthetic import bad_log, write_xlsx
from tests.hev_zygote import HEV_FAST  # a forked `hev` (tests/hev_zygote.py)
from tests.inprocess import run_hev


def hev(args, cwd, env=None, timeout=180):
    import os

    e = {**os.environ, **(env or {})}
    return subprocess.run([*HEV_FAST, "ingest", *args], cwd=cwd, env=e, capture_output=True, text=True, timeout=timeout)


def hev_here(args, cwd, env=None):
    import os

    return run_hev("ingest", *args, cwd=cwd, env={**os.environ, **(env or {})})


@pytest.fixture
def logs(tmp_path, ingest_base_log):
    d = tmp_path / "logs"
    write_xlsx(ingest_base_log, d / "GOOD_2007-04-09.xlsx")
    bad_log("missing_column", ingest_base_log, d / "BAD_2007-04-09.xlsx")
    return d


def test_batch_with_a_bad_file_exits_0_and_logs_to_mlflow(workdir, logs):
    r = hev_here(["source=can10hz", f"input={logs}", "output=cat", "hydra.run.dir=run", "ingest.progress=false"], workdir)
    assert r.returncode == 0, r.stderr
    assert "rejected" in r.stdout and "BAD_2007-04-09.xlsx" in r.stdout
    summary = json.loads((workdir / "run" / "summary.json").read_text())
    assert (summary["files_in"], summary["files_ok"], summary["files_rejected"], summary["trips"]) == (2, 1, 1, 1)
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"sqlite:///{workdir / 'mlflow.db'}")
    run = client.get_run(summary["mlflow_run_id"])
    assert run.data.metrics["files_rejected"] == 1 and run.data.metrics["rows_out"] == summary["rows_out"]
    assert run.data.params["source.name"] == "can10hz"
    names = {a.path for a in client.list_artifacts(run.info.run_id)}
    assert {"quarantine.json", "report.json", "summary.json"} <= names
    q = json.loads(Path(client.download_artifacts(run.info.run_id, "quarantine.json", str(workdir))).read_text())
    assert len(q) == 1 and "columns.speed_mps" in q[0]["reason"]


def test_strict_mode_stops_with_one_line_and_exit_2(tmp_path, logs):
    (logs / "GOOD_2007-04-09.xlsx").unlink()
    r = hev_here(["source=can10hz", f"input={logs}", "output=cat", "hydra.run.dir=run", "ingest.strict=true",
             "tracking.enabled=false"], tmp_path)
    assert r.returncode == 2
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("hev ingest: error:")]
    assert len(err) == 1 and "strict mode" in err[0] and "'Speed [km/h]'" in err[0]
    assert "Traceback" not in r.stderr


def test_bad_source_name_is_rejected_naming_the_group(tmp_path):
    r = hev_here(["source=nope", "tracking.enabled=false"], tmp_path)
    assert r.returncode == 2
    assert "source" in r.stderr and "nope" in r.stderr and "Traceback" not in r.stderr


def test_default_run_ingests_every_shipped_source(tmp_path):
    """No overrides: the CMAP logs and the 10 Hz samples, into ./data/catalog of the working dir."""
    r = hev(["tracking.enabled=false", "hydra.run.dir=run", "ingest.progress=false"], tmp_path)
    assert r.returncode == 0, r.stderr
    cat = pd.read_parquet(tmp_path / "data" / "catalog" / "catalog.parquet")
    assert set(cat["source"]) == {"cmap", "can10hz"}
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["files_rejected"] == 0 and s["trips"] == len(cat)
