"""`hev train -m` and `hev eval -m` on a real Ray cluster of two `ray start` nodes (issue 28, item 1).

The head and a second node are separate `ray start --block` processes (1 CPU each, no dashboard, a
75 MiB object store, each its own temp dir), started from a decoy folder that has a `conf/` and a
`data/` whose vehicle maps are garbage, without the test's MLFLOW_* / HEV_* variables; the sweeps
are launched from another folder (not the repository, a decoy `conf/` in it too) with
`hydra/launcher=ray_cluster hydra.launcher.ray.init.address=<head>`, a relative sweep folder and the
MLflow store named only in the launcher's MLFLOW_TRACKING_URI. Checked:

- `hev train -m` of 3 jobs (2, 3 and 100000 episodes): jobs ran on both nodes (each run's worker
  pid is a process of one node's tree, and the runs carry two Ray node ids, `hev.ray_node`), every
  child run is under the sweep's parent in the SQLite store, in the launcher's folder;
- the long job's worker is SIGKILLed mid-training: that job is FAILED (Ray does not re-run it,
  `max_retries: 0`) with its MLflow run, the others FINISHED, the sweep exits 1, nothing is
  RUNNING;
- `hev eval -m` of the two trained policies, tracked by a `hev server`: two FINISHED children on
  both nodes, each scored with the shipped maps (`input_sha256.model` is the hash of the shipped
  vehicle: the decoy maps in the nodes' folder, read, would fail the job);
- shutting each node down (SIGTERM to its `ray start --block`, what `ray stop` sends; worker node
  first, then the head) leaves none of their processes (`ps`). `ray stop` itself is not used: it
  stops every Ray process of the machine, another session's too.

Skipped where Ray or hydra-ray-launcher is not installed (the `cluster` extra): CI's clean venv has
neither, and the test takes minutes (11 min on 2 cores at a load average of 8 to 15, numba's kernels
compiled in the workers' first run). Run it by hand, with the `cluster`
extra installed, after any change to pipelines/ray_launcher.py, pipelines/ray_jobs.py,
conf/hydra/launcher/ray_cluster.yaml, the sweep callbacks (hevems_cli/tracking/sweep.py) or the
stage runner, and at each upgrade of ray or hydra-ray-launcher:
    python -m pytest tests/integration/test_ray_cluster.py -q -n 0 -s
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from hevems_cli import server, tracking
from hevems_cli.bench import short_cycle_csv
from hevems_cli.configs.common import VehicleConfig
from hevems_cli.model.build import model_hash
from hevems_cli.paths import SHIPPED_ROOT
from hevems_cli.tracking import liveness
from tests.ray_helpers import needs_ray, ray_processes, training_runs

pytestmark = needs_ray
RAY = Path(sys.executable).with_name("ray")
NODE_START_S = 300  # a loaded 2-core machine: a Ray node took minutes to start
START_ATTEMPTS = 3
GONE_WITHIN_S = 60  # after the SIGTERM to a node's `ray start`: its processes are gone (fixed before the run)
OBJECT_STORE_B = 78_643_200  # 75 MiB: the jobs pass only their configs
PORT_FLAGS = ("--node-manager-port", "--object-manager-port", "--dashboard-agent-listen-port",
              "--dashboard-agent-grpc-port", "--metrics-export-port", "--runtime-env-agent-port")


class Node:
    """One `ray start --block` process (its own session, temp dir and ports) and its stdout file."""

    def __init__(self, name: str, root: Path, cwd: Path, head: str | None, port: int):
        self.name, self.log, self.temp_dir, self.cwd = name, root / f"{name}.log", root / name, cwd
        env = {k: v for k, v in os.environ.items() if not k.startswith(("MLFLOW_", "HEV_"))}
        cmd = [str(RAY), "start", "--block", "--num-cpus=1", f"--object-store-memory={OBJECT_STORE_B}",
               "--disable-usage-stats", "--node-ip-address=127.0.0.1", f"--temp-dir={self.temp_dir}",
               *(f"{flag}={server.free_port()}" for flag in PORT_FLAGS)]
        cmd += [f"--address={head}"] if head else ["--head", f"--port={port}", "--include-dashboard=false",
                                                   f"--ray-client-server-port={server.free_port()}"]
        with open(self.log, "w") as out:
            self.proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                         start_new_session=True)

    def started(self) -> bool:
        """Whether the node came up (False: its `ray start` exited, or `NODE_START_S` passed)."""
        deadline = time.monotonic() + NODE_START_S
        while "Ray runtime started" not in self.log.read_text():
            if self.proc.poll() is not None or time.monotonic() > deadline:
                return False
            time.sleep(1.0)
        return True

    def processes(self) -> dict[int, str]:
        """The node's processes in `ps`: its `ray start`, the tree below it, and any process whose
        command line names the node's temp dir (one that lost its parent)."""
        procs = {} if self.proc.poll() is not None else {self.proc.pid: "ray start"}
        procs.update(ray_processes(self.proc.pid) if procs else {})
        rows = subprocess.run(["ps", "-e", "-o", "pid=,args="], capture_output=True, text=True, check=True).stdout
        for pid, args in (r.strip().split(None, 1) for r in rows.splitlines() if len(r.split()) > 1):
            if str(self.temp_dir) in args and int(pid) not in procs:
                procs[int(pid)] = args.split()[0].rsplit("/", 1)[-1]
        return procs

    def stop(self) -> dict[int, str]:
        """SIGTERM to `ray start` (what `ray stop` sends it); the node's processes still running
        `GONE_WITHIN_S` later (SIGKILLed then: they are this test's)."""
        procs = self.processes()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        left = liveness.wait_exited(list(procs), GONE_WITHIN_S, poll_s=0.5)
        for pid in left:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.proc.wait(timeout=30)
        return {pid: procs[pid] for pid in left}


@pytest.fixture
def cluster():
    """A head and one more node, started from a decoy folder; shut down (and checked) by the test."""
    root = Path(tempfile.mkdtemp(prefix="hevray", dir="/tmp"))  # Ray's socket paths must stay short
    decoy = root / "decoy"
    _decoy(decoy, maps=True)
    port, nodes = server.free_port(), []
    try:
        _start(nodes, "head", root, decoy, None, port)
        _start(nodes, "node2", root, decoy, f"127.0.0.1:{port}", port)
        yield f"127.0.0.1:{port}", nodes
    finally:
        for node in reversed(nodes):  # those a failed test left running
            node.stop()
        shutil.rmtree(root, ignore_errors=True)


def _start(nodes: list[Node], name: str, root: Path, cwd: Path, head: str | None, port: int) -> None:
    """Start a node (appended to `nodes`), a second time if the first did not come up: on a loaded
    machine Ray's own start-up can time out ("The current node timed out during startup": its
    raylet waits a fixed time for the node's dashboard agent, a Python process)."""
    for attempt in range(START_ATTEMPTS):
        nodes.append(Node(f"{name}" if attempt == 0 else f"{name}-{attempt}", root, cwd, head, port))
        if nodes[-1].started():
            nodes[-1].name = name
            return
        print(f"{name}: did not start (attempt {attempt + 1}): {nodes[-1].log.read_text()[-300:]}")
        nodes.pop().stop()
    raise AssertionError(f"{name}: no Ray node after {START_ATTEMPTS} attempts")


def _decoy(where: Path, maps: bool) -> None:
    """A `conf/` whose stage configs are bad input, and (`maps`) a `data/` whose default maps are garbage."""
    (where / "conf").mkdir(parents=True)
    for stage in ("train", "eval"):
        (where / "conf" / f"{stage}.yaml").write_text("defaults: [nothing_here]\ntrain: {episodes: -1}\n")
    if maps:
        shipped = VehicleConfig().maps_dir
        (where / shipped).mkdir(parents=True)
        for f in (SHIPPED_ROOT / shipped).glob("*.csv"):
            (where / shipped / f.name).write_text("not,a\nmap,\n")


def _hev(workdir: Path, env: dict, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hevems_cli.cli", *args], cwd=workdir, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _node_of(pid: int, trees: dict[str, dict[int, str]]) -> str | None:
    return next((name for name, procs in trees.items() if pid in procs), None)


def _train_and_kill(workdir: Path, address: str, nodes: list[Node]):
    """The 3-job train sweep; SIGKILL to the worker of the long job once it trains; (proc, stdout,
    stderr, the node of each job's worker by episodes, the killed pid)."""
    common = ["hydra/launcher=ray_cluster", f"hydra.launcher.ray.init.address={address}", "experiment=smoke",
              "cycle=file", f"cycle.path={short_cycle_csv(workdir)}", "train.plots=false", "train.log_every=1",
              "train.checkpoint_every=1"]
    proc = _hev(workdir, dict(os.environ), "train", "-m", *common, "train.episodes=2,3,100000", "hydra.sweep.dir=sweep")
    mc, seen, killed = tracking.client(), {}, None
    try:
        deadline = time.monotonic() + 1200
        while killed is None:
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            trees = {n.name: n.processes() for n in nodes}
            for run in training_runs(mc, "hev-train"):
                episodes, pid = run.data.params["train.episodes"], int(run.data.tags["hev.pid"])
                if _node_of(pid, trees) and episodes not in seen:
                    seen[episodes] = _node_of(pid, trees)
                if episodes == "100000" and episodes in seen:  # a worker of this test's nodes: ours to kill
                    killed = pid
            time.sleep(1.0)
        job_cwd = os.readlink(f"/proc/{killed}/cwd")  # the job runs in the launcher's folder, not its worker's
        os.kill(killed, signal.SIGKILL)
        out, err = proc.communicate(timeout=600)
        print(f"the killed job's working directory: {job_cwd}; its node's worker folder: {nodes[0].cwd}")
        assert Path(job_cwd) == workdir.resolve()
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc, out, err, seen, killed


def _sweep_runs(mc, stage: str):
    runs = mc.search_runs([tracking.experiment_id(mc, f"hev-{stage}")])
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    assert len(parents) == 1, [(r.info.run_id, r.data.tags) for r in runs]
    return parents[0], [r for r in runs if r.data.tags.get("mlflow.parentRunId") == parents[0].info.run_id], runs


def _check_train(workdir: Path, proc, err: str, seen: dict, killed: int) -> None:
    print(f"train sweep: exit {proc.returncode}; job nodes by episodes {seen}; killed worker pid {killed}")
    assert proc.returncode == 1, err[-3000:]
    assert "hev train: job 2 failed: its Ray worker died" in err and "hev sweep: 1 of 3 jobs failed" in err, err[-3000:]
    mc = tracking.client()
    parent, children, runs = _sweep_runs(mc, "train")
    by_episodes = {r.data.params["train.episodes"]: r for r in children}
    for r in children:
        print(f"  child {r.info.run_id} episodes={r.data.params['train.episodes']} {r.info.status} "
              f"node {r.data.tags.get('hev.ray_node', '?')[:12]} pid {r.data.tags['hev.pid']}")
    print(f"  parent {parent.info.run_id} {parent.info.status}; runs in the store: {len(runs)}")
    assert len(runs) == 4 and parent.info.status == "FAILED"
    assert {k: r.info.status for k, r in by_episodes.items()} == {"2": "FINISHED", "3": "FINISHED", "100000": "FAILED"}
    assert by_episodes["100000"].data.tags["hev.pid"] == str(killed)
    assert not tracking.running_runs(mc)
    assert len({r.data.tags["hev.ray_node"] for r in children}) == 2  # Ray's account: two nodes
    assert set(seen.values()) == {"head", "node2"}, seen  # the process trees' account
    assert "FAILED" in (workdir / "sweep" / "2" / "job_status.json").read_text()
    for job in ("0", "1"):  # the jobs wrote into the launcher's sweep folder, not the nodes' folder
        assert (workdir / "sweep" / job / "policy").is_dir()


def _eval_on_server(workdir: Path, address: str, nodes: list[Node]):
    """`hev eval -m` of the two trained policies, tracked by a `hev server`; (proc, out, err,
    children, node of each child's worker)."""
    grid = ["eval.dp.soc_step=0.002", "eval.dp.pe_step_w=1000", "eval.dp.progress=false", "eval.curve_min_points=5",
            "sdp.soc_step=0.01", "sdp.pe_step_w=2000", "sdp.tol_g=0.5", "sdp.progress=false", "eval.plots=false"]
    srv, url = server.start(server.free_port(), f"sqlite:///{workdir / 'server.db'}", workdir / "server-artifacts",
                            log_file=workdir / "server.log")
    try:
        env = dict(os.environ, MLFLOW_TRACKING_URI=url)
        proc = _hev(workdir, env, "eval", "-m", "hydra/launcher=ray_cluster", f"hydra.launcher.ray.init.address={address}",
                    "cycle=file", f"cycle.path={short_cycle_csv(workdir)}", *grid,
                    f"eval.runs=[{workdir / 'sweep' / '0'}],[{workdir / 'sweep' / '1'}]", "hydra.sweep.dir=eval-sweep")
        out, err = proc.communicate(timeout=1200)
        mc = tracking.client(url)
        parent, children, _runs = _sweep_runs(mc, "eval")
        running = tracking.running_runs(mc)
    finally:
        server.stop(srv)
    return proc, out, err, parent, children, running


@pytest.mark.slow
def test_train_and_eval_sweeps_on_a_two_node_ray_cluster(workdir, cluster):
    address, nodes = cluster
    _decoy(workdir, maps=False)
    proc, _out, err, seen, killed = _train_and_kill(workdir, address, nodes)
    _check_train(workdir, proc, err, seen, killed)
    proc, _out, err, parent, children, running = _eval_on_server(workdir, address, nodes)
    shipped = model_hash(VehicleConfig())  # cwd: the launcher's folder, no data/: the shipped maps
    print(f"eval sweep (hev server): exit {proc.returncode}; parent {parent.info.status}; children "
          f"{[(r.info.status, r.data.tags.get('hev.ray_node', '?')[:12]) for r in children]}")
    assert proc.returncode == 0, err[-3000:]
    assert parent.info.status == "FINISHED" and not running
    assert sorted(r.info.status for r in children) == ["FINISHED", "FINISHED"]
    assert {r.data.tags["input_sha256.model"] for r in children} == {shipped}
    assert len({r.data.tags["hev.ray_node"] for r in children}) == 2
    head_names = set(nodes[0].processes().values())
    for node in reversed(nodes):  # the worker node, then the head
        procs = node.processes()
        left = node.stop()
        print(f"{node.name}: {len(procs)} processes ({', '.join(sorted(set(procs.values())))}); "
              f"left after SIGTERM to `ray start`: {left or 'none'}")
        assert "raylet" in procs.values() and not left, (procs, left)
    assert "gcs_server" in head_names
