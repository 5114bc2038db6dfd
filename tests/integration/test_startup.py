"""Start-up of a short stage: background tracking (tracking.mode) records the same run as sync
tracking, after the stage has returned, and loses nothing when its recorder dies; the DP
progress bar honours HEV_NO_PROGRESS."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hevems_cli import tracking
from hevems_cli.bench import short_cycle_csv
from hevems_cli.cli import app
from hevems_cli.errors import HevError
from hevems_cli.tracking import journal as tracking_journal
from hevems_pipelines import hydra_internals
from tests.inprocess import run_hev

# background tracking: a recorder and the next `hev` command may meet a store that does not exist yet
# (tests/conftest.py `workdir`: new_store leaves the store to the stages)
pytestmark = pytest.mark.new_store
HEV = [sys.executable, "-m", "hevems_cli.cli"]
COARSE = ["dp.soc_step=0.005", "dp.pe_step_w=2000", "dp.plots=false", "dp.cache=false"]
# what differs between two runs of the same config by construction: processes, folders, names
VOLATILE_TAGS = {"hev.pid", "hev.pid_start", "hev.output_dir", "hev.tracking_mode", "mlflow.runName"}


def _cycle(where: Path) -> list[str]:
    return ["cycle=file", f"cycle.path={short_cycle_csv(where)}", "cycle.name=short"]


def _hev(workdir: Path, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), **(env or {})}
    return subprocess.run([*HEV, *args], cwd=workdir, env=env, capture_output=True, text=True, timeout=300)


def _dp(workdir: Path, out: str, *extra: str) -> Path:
    """`hev dp` in this process (tests/inprocess.py): the stage's process is not what these tests
    check, its background recorder (a process of its own either way) is."""
    res = run_hev("dp", *_cycle(workdir), *COARSE, f"hydra.run.dir={workdir / out}", *extra, cwd=workdir)
    assert res.returncode == 0, res.stderr
    return workdir / out


def _runs_of(mc, out_dir: Path) -> list:
    """The live (not deleted) runs whose output folder is `out_dir`."""
    exp = mc.get_experiment_by_name("hev-dp")
    runs = mc.search_runs([exp.experiment_id], filter_string=f"tags.`hev.output_dir` = '{out_dir.resolve()}'")
    return list(runs)


def _artifacts(mc, run_id: str, path: str | None = None) -> set[str]:
    found = set()
    for a in mc.list_artifacts(run_id, path):
        found |= _artifacts(mc, run_id, a.path) if a.is_dir else {a.path}
    return found


def test_a_background_run_is_the_run_sync_tracking_records(workdir):
    sync_dir = _dp(workdir, "sync", "tracking.mode=sync")
    bg_dir = _dp(workdir, "bg")  # the dp default: background
    bg_id = tracking.wait_recorded(bg_dir)
    mc = tracking.client()
    sync_run, bg_run = mc.get_run(json.loads((sync_dir / "summary.json").read_text())["mlflow_run_id"]), mc.get_run(bg_id)
    assert json.loads((bg_dir / "summary.json").read_text())["mlflow_run_id"] == bg_id  # filled in by the recorder
    assert (sync_run.info.status, bg_run.info.status) == ("FINISHED", "FINISHED")
    assert bg_run.info.start_time <= bg_run.info.end_time
    sp, bp = dict(sync_run.data.params), dict(bg_run.data.params)
    assert (sp.pop("tracking.mode"), bp.pop("tracking.mode")) == ("sync", "background")
    assert sp == bp
    sm, bm = sync_run.data.metrics, bg_run.data.metrics
    assert sm.keys() == bm.keys()
    assert {k: v for k, v in sm.items() if not k.endswith("_s")} == {  # *_s: timings
        k: v for k, v in bm.items() if not k.endswith("_s")}
    st, bt = sync_run.data.tags, bg_run.data.tags
    assert {k: v for k, v in st.items() if k not in VOLATILE_TAGS} == {
        k: v for k, v in bt.items() if k not in VOLATILE_TAGS}
    assert bt["hev.output_dir"] == str(bg_dir.resolve()) and bt["hev.tracking_mode"] == "background"
    assert _artifacts(mc, sync_run.info.run_id) == _artifacts(mc, bg_id)
    stored = mc.download_artifacts(bg_id, "summary.json", str(workdir))
    assert json.loads(Path(stored).read_text()) == json.loads((bg_dir / "summary.json").read_text())
    assert not list(tracking.pending_dir(tracking.tracking_uri()).glob("*.json"))  # nothing pending


def test_a_recorder_killed_at_once_loses_nothing(workdir):
    out = _dp(workdir, "bg")
    pointer = tracking.pending_dir(tracking.tracking_uri()) / f"{json.loads((out / tracking.JOURNAL).read_text())['id']}.json"
    if pointer.exists():  # the recorder had not finished yet: kill it
        try:
            os.kill(json.loads(pointer.read_text())["recorder_pid"], signal.SIGKILL)
        except ProcessLookupError:
            pass
    res = _hev(workdir, "runs", "--repair")
    assert res.returncode == 0, res.stderr
    mc = tracking.client()
    runs = _runs_of(mc, out)
    assert len(runs) == 1 and runs[0].info.status == "FINISHED"  # recorded once: by the recorder or the repair
    assert tracking.read_journal(out / tracking.JOURNAL)["recorded"]["run_id"] == runs[0].info.run_id
    assert not pointer.exists()


def test_a_journal_left_halfway_is_recorded_once_by_repair(workdir, monkeypatch):
    def no_recorder(journal):
        raise OSError("no recorder in this test")

    monkeypatch.setattr(tracking_journal, "spawn_recorder", no_recorder)
    res = CliRunner().invoke(app, ["dp", *_cycle(workdir), *COARSE, f"hydra.run.dir={workdir / 'bg'}"])
    assert res.exit_code == 0, res.output
    out, journal = workdir / "bg", workdir / "bg" / tracking.JOURNAL
    listed = run_hev("runs", cwd=workdir)
    assert "1 journal(s) not in MLflow yet" in listed.stdout and "recorder none" in listed.stdout
    # a recorder that died after opening the run: the run exists, RUNNING, half logged
    monkeypatch.setattr(tracking_journal, "_log_metric_rows", lambda sr, rows: (_ for _ in ()).throw(RuntimeError("killed")))
    with pytest.raises(HevError):
        tracking.record_journal(journal)
    partial = tracking.read_journal(journal)["partial_run_id"]
    mc = tracking.client()
    assert mc.get_run(partial).info.status == "RUNNING"
    # another process repairs: this one holds the partial run (its pid is the run's hev.pid, alive)
    res = _hev(workdir, "runs", "--repair")
    assert res.returncode == 0, res.stderr
    runs = _runs_of(mc, out)
    assert len(runs) == 1 and runs[0].info.status == "FINISHED" and runs[0].info.run_id != partial
    assert mc.get_run(partial).info.lifecycle_stage == "deleted"
    summary = json.loads((out / "summary.json").read_text())
    assert runs[0].data.metrics["fuel_g"] == pytest.approx(summary["fuel_g"])
    assert summary["mlflow_run_id"] == runs[0].info.run_id
    assert "not in MLflow yet" not in run_hev("runs", cwd=workdir).stdout


def test_a_failed_background_stage_is_recorded_failed(workdir):
    res = run_hev("dp", "cycle=file", f"cycle.path={workdir / 'missing.csv'}", *COARSE,
                  f"hydra.run.dir={workdir / 'bad'}", cwd=workdir)
    assert res.returncode == 2 and "missing.csv" in res.stderr
    run_id = tracking.wait_recorded(workdir / "bad")
    run = tracking.client().get_run(run_id)
    assert run.info.status == "FAILED" and run.data.params["cycle.path"] == str(workdir / "missing.csv")


@pytest.mark.parametrize("no_progress", [True, False])
def test_the_dp_progress_bar_honours_hev_no_progress(workdir, no_progress):
    env = {"HEV_NO_PROGRESS": "1"} if no_progress else {}
    base = {k: v for k, v in os.environ.items() if k != "HEV_NO_PROGRESS"}
    res = subprocess.run([*HEV, "dp", *_cycle(workdir), *COARSE, "tracking.enabled=false",
                          f"hydra.run.dir={workdir / 'run'}"], cwd=workdir, capture_output=True, text=True,
                         env={**base, "PYTHONPATH": os.pathsep.join(sys.path), **env}, timeout=300)
    assert res.returncode == 0, res.stderr
    assert ("DP backward" in res.stderr) is not no_progress


PLOTS = ["dp.soc_step=0.005", "dp.pe_step_w=2000", "dp.cache=false"]  # COARSE with the figures on
FIGURES = {"plots/soc.png", "plots/power_split.png"}
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_a_background_stage_leaves_its_figures_to_the_recorder(workdir):
    """The stage never imports matplotlib; the recorder draws the figures before it logs the
    artifacts, so the run gets the artifacts a sync run of the same config gets."""
    sync = run_hev("dp", *_cycle(workdir), *PLOTS, f"hydra.run.dir={workdir / 'sync'}", "tracking.mode=sync", cwd=workdir)
    assert sync.returncode == 0, sync.stderr
    bg = subprocess.run([sys.executable, "-X", "importtime", "-m", "hevems_cli.cli", "dp", *_cycle(workdir), *PLOTS,
                         f"hydra.run.dir={workdir / 'bg'}"], cwd=workdir, capture_output=True, text=True, timeout=300,
                        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert bg.returncode == 0, bg.stderr
    imported = [ln.rsplit("|", 1)[-1].strip() for ln in bg.stderr.splitlines() if ln.startswith("import time:")]
    assert "numpy" in imported and "pyarrow.parquet" in imported  # the importtime listing is there ...
    # ... without matplotlib, pandas (the stage writes its Parquet from numpy columns), pydantic
    # (Typer's option typing: a stage command goes straight to Hydra), torch or mlflow
    heavy = {"matplotlib", "pandas", "pydantic", "torch", "mlflow"}
    assert not [m for m in imported if m.split(".")[0] in heavy]
    # numba's BLAS probe skipped (hevems_cli/numba_start.py): its blocked attempt is listed, but no
    # part of scipy.linalg (its private modules: _basic, _decomp, ...) is loaded
    assert not [m for m in imported if m.startswith("scipy.linalg._")]
    bg_id = tracking.wait_recorded(workdir / "bg")
    mc = tracking.client()
    sync_id = json.loads((workdir / "sync" / "summary.json").read_text())["mlflow_run_id"]
    assert FIGURES <= _artifacts(mc, sync_id)
    assert _artifacts(mc, bg_id) == _artifacts(mc, sync_id)
    for name in ("soc.png", "power_split.png"):
        assert (workdir / "bg" / name).read_bytes()[:8] == PNG_MAGIC
    summary = json.loads((workdir / "bg" / "summary.json").read_text())
    assert "figures_pending" not in summary and summary["mlflow_run_id"] == bg_id


def test_figures_a_dead_recorder_left_are_drawn_by_repair(workdir, monkeypatch):
    def no_recorder(journal):
        raise OSError("no recorder in this test")

    monkeypatch.setattr(tracking_journal, "spawn_recorder", no_recorder)
    res = CliRunner().invoke(app, ["dp", *_cycle(workdir), *PLOTS, f"hydra.run.dir={workdir / 'bg'}"])
    assert res.exit_code == 0, res.output
    out = workdir / "bg"
    assert not (out / "soc.png").exists() and not (out / "power_split.png").exists()
    assert "soc.png, power_split.png" in json.loads((out / "summary.json").read_text())["figures_pending"]
    res = run_hev("runs", "--repair", cwd=workdir)
    assert res.returncode == 0, res.stderr
    (run,) = _runs_of(tracking.client(), out)
    assert FIGURES <= _artifacts(tracking.client(), run.info.run_id)
    assert (out / "soc.png").read_bytes()[:8] == PNG_MAGIC
    assert "figures_pending" not in json.loads((out / "summary.json").read_text())


def test_untracked_and_sync_stages_draw_their_figures_themselves(workdir):
    for mode in ("tracking.enabled=false", "tracking.mode=sync"):
        out = workdir / mode.split("=")[0]
        res = run_hev("dp", *_cycle(workdir), *PLOTS, f"hydra.run.dir={out}", mode, cwd=workdir)
        assert res.returncode == 0, res.stderr
        assert (out / "soc.png").read_bytes()[:8] == PNG_MAGIC and (out / "power_split.png").is_file()
        assert "figures_pending" not in json.loads((out / "summary.json").read_text())


def test_a_single_run_composes_its_config_once(workdir, monkeypatch):
    calls = []
    Hydra = hydra_internals.internal("hydra")
    compose_config = Hydra.compose_config

    def counted(self, *args, **kwargs):
        calls.append(kwargs.get("run_mode"))
        return compose_config(self, *args, **kwargs)

    monkeypatch.setattr(Hydra, "compose_config", counted)
    res = CliRunner().invoke(app, ["dp", *_cycle(workdir), *COARSE, "tracking.enabled=false",
                                   f"hydra.run.dir={workdir / 'run'}"])
    assert res.exit_code == 0, res.output
    assert len(calls) == 1
    assert json.loads((workdir / "run" / "summary.json").read_text())["fuel_g"] > 0


@pytest.mark.parametrize("argv", [
    ["dp"], ["dp", "cycle=udds", "dp.soc_step=0.002"], ["dp", "--help"], ["dp", "-m", "seed=0,1"],
    ["dp", "--cfg", "job", "-p", "dp"], ["train", "+x=1", "~y", "z=[1,2]"], ["simulate", "-h"],
    ["ingest", "source=can", "--info"], ["eval", "udds", "policy=a"], ["eval", "cycle=udds"], ["eval", "--help"],
    ["eval"], ["dp", "-x", "--unknown=3", "plain", "a b"],
])
def test_the_stage_fast_path_hands_hydra_what_typer_hands_it(argv, monkeypatch):
    """`hev STAGE ...` skips Typer's command tree (cli.stage_argv): the same (stage, arguments)
    must reach `run_hydra` as through Typer's own parsing of the same command line."""
    import hevems_pipelines.runner
    from hevems_cli.cli import stage_argv

    seen = []
    monkeypatch.setattr(hevems_pipelines.runner, "run_hydra", lambda stage, args: seen.append((stage, list(args))))
    res = CliRunner().invoke(app, argv)
    assert res.exit_code == 0, res.output
    assert [stage_argv(argv)] == seen


@pytest.mark.parametrize("argv", [[], ["--version"], ["cycles"], ["bench", "dp"], ["dp", "--", "x=1"]])
def test_other_commands_go_through_typer(argv):
    from hevems_cli.cli import stage_argv

    assert stage_argv(argv) is None


def _shipped_csvs() -> list[Path]:
    from hevems_cli.paths import DATA_DIR

    return sorted([*(DATA_DIR / "cycles" / "standard").glob("*.csv"), *(DATA_DIR / "maps").glob("*/*.csv")])


def test_the_plain_csv_reader_reads_every_shipped_csv_as_pandas_does(workdir):
    """hevems_cli.numcsv replaces `pandas.read_csv` on the `hev dp` path: on every shipped CSV it
    accepts, the same header and the same float64 bits; the ones `hev dp cycle=udds` reads (and
    the tests' short cycle) must be among those it accepts, or pandas comes back."""
    import pandas as pd

    from hevems_cli.bench import short_cycle_csv
    from hevems_cli.numcsv import read_numeric_csv
    from hevems_cli.paths import DATA_DIR

    accepted = set()
    for path in [*_shipped_csvs(), short_cycle_csv(workdir)]:
        plain = read_numeric_csv(path, comment="#")
        if plain is None:
            continue
        accepted.add(path)
        header, data = plain
        df = pd.read_csv(path, comment="#")
        assert header == [str(c) for c in df.columns], path
        assert data.dtype == np.float64 and data.tobytes() == df.to_numpy(float).tobytes(), path
    maps = DATA_DIR / "maps" / "prius_thsii_lian"
    needed = {DATA_DIR / "cycles" / "standard" / "udds.csv", short_cycle_csv(workdir),
              *(maps / f for f in ("engine_bsfc_map_gpkWh.csv", "generator_MG1_max_torque.csv",
                                   "motor_MG2_max_torque.csv", "generator_MG1_eta_quarter_map.csv",
                                   "motor_MG2_eta_quarter_map.csv", "battery_Voc_R_vs_SoC.csv"))}
    assert needed <= accepted
    assert len(accepted) >= 15  # every standard cycle, most maps


@pytest.mark.parametrize("text", ['t,v\n0,"1"\n', "t,v\n0,\n", "t,v\n0,1_000\n", "t,v\n0,nan\n", "t,v\n0,abc\n",
                                  "t,v\n0,1,2\n", "t,t\n0,1\n", "t,v\n0,1 # note\n", "t,v\n"])
def test_the_plain_csv_reader_leaves_anything_else_to_pandas(tmp_path, text):
    from hevems_cli.numcsv import read_numeric_csv

    path = tmp_path / "odd.csv"
    path.write_text(text)
    assert read_numeric_csv(path, comment="#") is None


def test_columns_are_written_as_the_same_parquet_file_as_their_dataframe(tmp_path):
    """`write_parquet_atomic` of {column: array} (no pandas) gives the file `from_pandas` gives,
    byte for byte, b"pandas" metadata and provenance included (NaN: through pandas, as null)."""
    import pandas as pd

    from hevems_cli.io import write_parquet_atomic

    rng = np.random.default_rng(0)
    cols = {"time_s": np.arange(1369.0), "p_engine_w": rng.normal(size=1369) * 1e4,
            "cost": np.r_[rng.random(1368), np.inf], "n": np.arange(1369) - 5,
            "feasible": rng.random(1369) > 0.3}
    for variant in (cols, {**cols, "cost": np.r_[np.nan, cols["cost"][1:]]}):
        a = write_parquet_atomic(variant, tmp_path / "a.parquet", {"cycle": "udds", "soc_points": 701})
        b = write_parquet_atomic(pd.DataFrame(variant), tmp_path / "b.parquet", {"cycle": "udds", "soc_points": 701})
        assert a.read_bytes() == b.read_bytes()


def test_a_dp_result_trajectory_is_the_frame_of_its_columns():
    """DPResult.trajectory (made on first use) is what `evaluate_actions` returned before: the
    DataFrame of the columns, in TRAJECTORY_COLUMNS order, the DP figures computed from either."""
    import pandas as pd

    from hevems_cli.configs.common import ProblemConfig, VehicleConfig
    from hevems_cli.configs.dp import DPGridConfig
    from hevems_cli.cycles import Cycle
    from hevems_cli.dp import solve
    from hevems_cli.model.api import TRAJECTORY_COLUMNS, evaluate_actions, prepare_steps, trajectory_figures
    from hevems_cli.model.build import build_powertrain

    pt = build_powertrain(VehicleConfig())
    c = Cycle.standard("japan_10_15")
    steps = prepare_steps(pt, Cycle("short", c.time_s[:210], c.speed_mps[:210]))
    res = solve(pt, steps, ProblemConfig(), DPGridConfig(soc_step=0.005, pe_step_w=2000.0, progress=False))
    assert list(res.columns) == TRAJECTORY_COLUMNS
    old = evaluate_actions(pt, steps, res.pe_w, 0.6, ProblemConfig().soc_ref, ProblemConfig().delta)
    pd.testing.assert_frame_equal(res.trajectory, old, check_exact=True)
    assert trajectory_figures(old, steps.distance_m, 0.74) == trajectory_figures(res.columns, steps.distance_m, 0.74)
    assert res.summary()["cost_running"] == float(old["cost"].sum())


def test_numba_without_its_blas_probe_still_compiles_linear_algebra():
    """After `skip_blas_probe` (what `hev dp` does first), a kernel compiled later in the same
    process can still use np.dot and np.linalg (numba imports SciPy for them when it compiles),
    with numpy's results; and `hev dp`'s own kernels load as before."""
    code = """
import sys
import numpy as np
from numba import njit
from hevems_cli.numba_start import skip_blas_probe
assert skip_blas_probe()
assert "scipy.linalg" not in sys.modules
import numba.np.arraymath as am
assert am._HAVE_BLAS is False
@njit
def f(a, b):
    return np.dot(a, b), np.linalg.solve(a, b)
a = np.array([[2.0, 1.0], [1.0, 3.0]]); b = np.array([1.0, 2.0])
d, x = f(a, b)
assert np.allclose(d, a @ b) and np.allclose(x, np.linalg.solve(a, b))
assert not skip_blas_probe()  # once only
print("ok")
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


def test_the_agents_optimisers_never_import_torch_dynamo():
    """A training process builds, steps, saves and restores its agents' optimisers without
    importing torch._dynamo (2-3 s of CPU; hevems_cli/agents/eager_adam.py): a fresh process, the
    agents of `hev train` (DDPG's two optimisers, DQL's, BC's)."""
    code = """
import sys
import torch
from hevems_cli.agents.registry import make_agent
from hevems_cli.configs.train import BCConfig, DDPGConfig, DQLConfig
for cfg in (DDPGConfig(), DQLConfig(), BCConfig()):
    agent = make_agent(cfg, obs_dim=4, pe_max_w=57000.0, num_envs=1)
    nets = [n for n in vars(agent).values() if isinstance(n, torch.nn.Module)]
    for opt in [o for o in vars(agent).values() if isinstance(o, torch.optim.Optimizer)]:
        opt.zero_grad()
        sum(p.sum() for n in nets for p in n.parameters()).backward()
        opt.step()
        opt.load_state_dict(opt.state_dict())
print("torch._dynamo" in sys.modules)
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "False"


def test_a_dp_cache_hit_loads_no_pandas_and_writes_the_same_trajectory(workdir):
    """The second `hev dp` of a config in a folder takes DP's solution from its cache (read from
    Arrow buffers, hevems_cli/dp/cache.py): still no pandas, and the same trajectory.parquet,
    byte for byte, as the run that solved it."""
    dp = ["dp", *_cycle(workdir), "dp.soc_step=0.005", "dp.pe_step_w=2000", "dp.plots=false", "tracking.enabled=false"]
    first = _hev(workdir, *dp, f"hydra.run.dir={workdir / 'first'}")
    assert first.returncode == 0, first.stderr
    hit = subprocess.run([sys.executable, "-X", "importtime", "-m", "hevems_cli.cli", *dp,
                          f"hydra.run.dir={workdir / 'hit'}"], cwd=workdir, capture_output=True, text=True,
                         timeout=300, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert hit.returncode == 0, hit.stderr
    imported = [ln.rsplit("|", 1)[-1].strip() for ln in hit.stderr.splitlines() if ln.startswith("import time:")]
    assert "pyarrow.parquet" in imported and not [m for m in imported if m.split(".")[0] == "pandas"]
    assert json.loads((workdir / "hit" / "summary.json").read_text())["cache_hit"] is True
    assert (workdir / "hit" / "trajectory.parquet").read_bytes() == (workdir / "first" / "trajectory.parquet").read_bytes()


HELP_IMPORTS = """
import sys
from hevems_cli.cli import app
try:
    app(sys.argv[1:])
except SystemExit as exc:
    assert exc.code == 0, exc.code
print("MODULES", *sorted({m.split(".")[0] for m in sys.modules}))
"""


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["cycles", "--help"]])
def test_hev_help_and_version_import_no_stage_library(argv, workdir):
    """`hev --help` and friends stay a fraction of a second (hevems_cli/cli.py imports each command's
    modules inside it): none of MLflow, torch, matplotlib, pandas, Hydra, numba or numpy is loaded."""
    res = subprocess.run([sys.executable, "-c", HELP_IMPORTS, *argv], cwd=workdir, capture_output=True, text=True,
                         timeout=120, env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert res.returncode == 0, res.stderr
    loaded = set(res.stdout.splitlines()[-1].split()[1:])
    assert "typer" in loaded and "hevems_cli" in loaded  # the listing is there ...
    heavy = {"mlflow", "torch", "matplotlib", "pandas", "hydra", "omegaconf", "numba", "numpy", "sqlalchemy"}
    assert not loaded & heavy, sorted(loaded & heavy)  # ... without any of these
