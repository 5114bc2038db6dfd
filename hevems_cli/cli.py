"""`hev`: the command line. Stage subcommands hand everything after them to Hydra.

The top layer: the one module outside `pipelines/` that imports it. Each command imports what it
runs inside its own body, on purpose: with the stage layer and the pandas-backed library at module
top, `hev --help` took 2.1 s instead of 0.46 s (measured; `python -X importtime`: hevems_pipelines.runner
0.56 s (Hydra, pandas via hevems_cli.io), hevems_cli.catalog 0.73 s, mlflow 1.3 s, torch 1.5 s),
and every command would pay for every other command's imports.
"""

from __future__ import annotations

import importlib
import inspect
import subprocess
import sys

import typer

from hevems_cli import installed_version
from hevems_cli.errors import HevError

STAGES = ("simulate", "ingest", "dp", "sdp", "train", "eval", "validate")


def _eval_args(args: list[str]) -> list[str]:
    """`hev eval CYCLE ...` is `hev eval cycle=CYCLE ...`."""
    if args and not args[0].startswith("-") and "=" not in args[0]:
        return [f"cycle={args[0]}", *args[1:]]
    return args


def stage_argv(argv: list[str]) -> tuple[str, list[str]] | None:
    """(stage, the arguments Hydra gets) of `hev STAGE ARGS...`, or None for any other command.

    A stage command hands every argument after its name to Hydra, unread (HYDRA_ARGS), so `hev`
    can do that itself without building Typer's command tree: that costs ~0.1 s of CPU (Typer
    types every option of every command, importing pydantic), of a ~1.5 s `hev dp`. "--" is left
    to Typer (Click swallows it); tests/integration/test_startup.py checks that both give Hydra the same list."""
    if not argv or argv[0] not in STAGES or "--" in argv:
        return None
    args = list(argv[1:])
    return argv[0], _eval_args(args) if argv[0] == "eval" else args


def _run_stage(stage: str, args: list[str]) -> None:
    """`run_hydra`, the cyclic collector paused until the stage is about to run (hevems_cli/gc_start.py)."""
    from hevems_cli import gc_start

    gc_start.pause()
    try:
        from hevems_pipelines.runner import run_hydra  # lazy: see the module docstring

        run_hydra(stage, args)
    finally:
        gc_start.resume()


class _Hev(typer.Typer):
    def __call__(self, *args, **kwargs):
        stage = None if args or kwargs else stage_argv(sys.argv[1:])
        if stage is None:
            return super().__call__(*args, **kwargs)
        _run_stage(*stage)
        sys.exit(0)


app = _Hev(
    help="hev: energy management of power-split hybrid electric vehicles "
    "(ingest logs, DP optimum, DDPG/DQL training, evaluation).",
    no_args_is_help=True,
    add_completion=False,
)

# Hydra parses these arguments; Typer must not touch them (not even --help)
HYDRA_ARGS = {"allow_extra_args": True, "ignore_unknown_options": True, "help_option_names": []}


def _print_version(value: bool) -> None:
    if value:
        print(f"hev (hevems) {installed_version()}")
        raise typer.Exit()


@app.callback()
def _options(version: bool = typer.Option(False, "--version", is_eager=True, callback=_print_version,
                                          help="print the installed hevems version and exit")) -> None:
    """hev: energy management of power-split hybrid electric vehicles."""


def _stage(name: str, help_text: str):
    def command(ctx: typer.Context) -> None:
        _run_stage(name, list(ctx.args))

    command.__doc__ = help_text
    app.command(name, context_settings=HYDRA_ARGS, help=help_text)(command)


_stage("simulate", "Run a controller (rule-based baseline) over a cycle: trajectory and summary.json.")
_stage("validate", "The model against the measured car: EPA FTP-75 and HWFET (SAE J1711 balanced) vs unadjusted values.")
_stage("ingest", "Field logs (10 Hz CAN/GPS .xlsx, CSV) -> validated 1 s Parquet trips and a catalog.")
_stage("dp", "Dynamic programming: the globally optimal power split on a cycle (numba kernel).")
_stage("sdp", "Stochastic DP: a driver Markov chain from trips, its shortest-path optimum and causal policy.")
_stage("train", "Train DDPG, expert-guided DDPG or DQL (Hydra sweeps with -m).")


@app.command("eval", context_settings=HYDRA_ARGS,
             help="Evaluate trained policies, DP and the rule baseline on CYCLE; figures and Table 3.")
def eval_(ctx: typer.Context) -> None:
    _run_stage("eval", _eval_args(list(ctx.args)))


cycles_app = typer.Typer(help="List and inspect the shipped and ingested cycles.", invoke_without_command=True)
app.add_typer(cycles_app, name="cycles")


@cycles_app.callback()
def cycles_list(ctx: typer.Context,
                catalog_dir: str = typer.Option("data/catalog", help="catalog of ingested trips")) -> None:
    """List the shipped standard cycles and the ingested trips."""
    if ctx.invoked_subcommand is not None:
        return
    from hevems_cli.catalog import list_trips  # lazy (pandas): see the module docstring
    from hevems_cli.cycles import Cycle, standard_names

    print(f"{'name':<24} {'samples':>8} {'duration_s':>11} {'distance_km':>12} {'max_kmh':>8}  kind")
    for name in standard_names():
        i = Cycle.standard(name).info()
        print(f"{name:<24} {i['samples']:>8} {i['duration_s']:>11.0f} {i['distance_km']:>12.3f} "
              f"{i['max_speed_kmh']:>8.1f}  standard")
    for row in list_trips(catalog_dir):
        print(f"{row['name']:<24} {row['samples']:>8} {row['duration_s']:>11.0f} "
              f"{row['distance_km']:>12.3f} {row['max_speed_kmh']:>8.1f}  {row['kind']}")


@cycles_app.command("show")
def cycles_show(name: str, catalog_dir: str = typer.Option("data/catalog")) -> None:
    """Figures and provenance of one cycle (standard name, named trip, trip id or file)."""
    from hevems_cli.cycles import resolve_cycle  # lazy (pandas): see the module docstring

    try:
        cyc = resolve_cycle(name, catalog_dir)
    except HevError as exc:
        print(f"hev cycles: error: {exc}", file=sys.stderr)
        raise typer.Exit(2) from exc
    info = cyc.info()
    info["source"] = cyc.source
    info["mean_speed_kmh"] = round(cyc.distance_km / max(cyc.duration_s, 1e-9) * 3600.0, 1)
    info["idle_fraction"] = round(float((cyc.speed_mps < 0.1).mean()), 3)
    info.update(cyc.metadata)
    for k, v in info.items():
        print(f"{k:>16}: {v}")


@app.command("ui")
def ui(port: int = typer.Option(5000, help="port of the MLflow UI"),
       host: str = typer.Option("127.0.0.1")) -> None:
    """Start the MLflow UI on the local tracking store."""
    from hevems_cli.tracking import tracking_uri  # lazy (Hydra): see the module docstring

    uri = tracking_uri()
    print(f"MLflow UI on http://{host}:{port} for {uri}")
    raise typer.Exit(subprocess.call([sys.executable, "-m", "mlflow", "ui", "--backend-store-uri", uri,
                                      "--host", host, "--port", str(port)]))


@app.command("server")
def server(port: int = typer.Option(5000, help="TCP port"),
           backend_store_uri: str = typer.Option(None, help="database of runs: sqlite:///FILE (default "
                                                 "./mlflow-server.db) or postgresql://USER:PASS@HOST:PORT/DB"),
           artifacts_destination: str = typer.Option(None, help="where the server keeps artifacts "
                                                     "(default ./mlartifacts-server)"),
           host: str = typer.Option("127.0.0.1", help="interface to listen on (no authentication: "
                                    "keep 127.0.0.1 unless the network is trusted)")) -> None:
    """Start an MLflow tracking server; stages use it with MLFLOW_TRACKING_URI=http://HOST:PORT."""
    from hevems_cli import server as server_lib  # lazy: see the module docstring

    try:
        code = server_lib.serve(port, backend_store_uri, artifacts_destination, host)
    except HevError as exc:
        print(f"hev server: error: {exc}", file=sys.stderr)
        raise typer.Exit(2) from exc
    raise typer.Exit(code)


bench_app = typer.Typer(help="Benchmarks: a table with the machine, the command and the figures.")
app.add_typer(bench_app, name="bench")


def _bench(name: str, help_text: str):
    def command(json_path: str = typer.Option(None, "--json", help="also write the figures to FILE"),
                quick: bool = typer.Option(False, "--quick", help="a smaller, faster variant"),
                repeats: int = typer.Option(None, "--repeats", min=1,
                                            help="repeats behind each ratio (median [min, max]; default 3)")) -> None:
        # by name, on demand: the benchmarks import torch and the DP kernel (~1-3 s), which no
        # other command should pay for
        module = importlib.import_module(f"hevems_cli.bench.{name}")
        if "repeats" in inspect.signature(module.main).parameters:
            module.main(json_path=json_path, quick=quick, repeats=repeats)
        elif repeats is not None:
            print(f"hev bench {name}: error: --repeats: this benchmark reports no ratio over repeats", file=sys.stderr)
            raise typer.Exit(2)
        else:
            module.main(json_path=json_path, quick=quick)

    bench_app.command(name, help=help_text)(command)


_bench("dp", "DP kernel: numba vs numpy reference on UDDS, and the N*S*A scaling table.")
_bench("ingest", "Ingest rows/s on an 8-hour 10 Hz log against pandas+openpyxl; peak memory per CSV size.")
_bench("train", "Environment steps/s, updates/s and episodes to reach DP within 5% / 3%.")
_bench("eval", "Per-step decision latency of exported policies.")
_bench("sdp", "SDP value-iteration sweep: numba vs numpy reference; `hev sdp` on the training split (60 s target).")
_bench("scale", "Jobs per minute of a 16-job sweep per launcher; tracking overhead per metric (SQLite, server).")


@bench_app.command("peers")
def bench_peers(json_path: str = typer.Option(None, "--json", help="also write the figures to FILE"),
                quick: bool = typer.Option(False, "--quick", help="3 episodes, the seed's settings only"),
                episodes: int = typer.Option(None, "--episodes", min=1, help="episodes per run (default 30; 3 with --quick)"),
                jobs: int = typer.Option(1, "--jobs", min=1, help="runs at a time, one core and one thread each"),
                search: int = typer.Option(None, "--search", min=1, help="tune ours and SB3 DDPG/TD3 by the same "
                                           "Optuna search of N trials each (default 6 episodes a trial; "
                                           "also pip install \"hevems\\[search]\")"),
                search_dir: str = typer.Option("outputs/bench_peers_search", "--search-dir",
                                               help="where the searches' Optuna studies live (resumable)")) -> None:
    """Our agents beside Stable-Baselines3 DDPG/TD3/SAC/DQN on the same env and step budget (pip install "hevems\\[peers]")."""
    # on demand, as `_bench`: torch (and SB3 where installed) only for this command
    if search:
        importlib.import_module("hevems_cli.bench.peer_search").main(search, episodes=episodes or 6, jobs=jobs,
                                                                     json_path=json_path, out_dir=search_dir)
        return
    importlib.import_module("hevems_cli.bench.peers").main(json_path=json_path, quick=quick, episodes=episodes, jobs=jobs)


@bench_app.command("convergence")
def bench_convergence(json_path: str = typer.Option(None, "--json", help="also write the figures (and every run's "
                                                    "evaluations) to FILE"),
                      quick: bool = typer.Option(False, "--quick", help="2 seeds, a few episodes on a short cycle"),
                      seeds: int = typer.Option(None, "--seeds", min=1, help="seeds per agent and signal (default 5)"),
                      signals: str = typer.Option(None, "--signals", help="comma-separated: paper, default (default both)"),
                      agents: str = typer.Option(None, "--agents", help="comma-separated: ddpg_expert, ddpg, dql, bc "
                                                 "(default all)"),
                      experts: str = typer.Option(None, "--experts", help="comma-separated: dp, logged, sdp: each guided "
                                                  "agent once per expert (default: the config's, dp)")) -> None:
    """Episodes and seconds to 5 % / 3 % of DP (charge-sustaining), final gap: ddpg_expert, ddpg, dql, bc."""
    # on demand, as `_bench`: torch and the DP kernel only for this command
    bench = importlib.import_module("hevems_cli.bench.convergence")
    try:
        bench.chosen_signals(signals)
        bench.agent_jobs(agents, experts)
    except HevError as exc:
        print(f"hev bench convergence: error: {exc}", file=sys.stderr)
        raise typer.Exit(2) from exc
    bench.main(json_path=json_path, quick=quick, seeds=seeds, signals=signals, agents=agents, experts=experts)


@app.command("demo", context_settings=HYDRA_ARGS,
             help="The whole pipeline on the shipped data (ingest, DP, three agents, eval): the "
                  "comparison table. `hev demo --help` for its options.")
def demo(ctx: typer.Context) -> None:
    from hevems_pipelines import demo as demo_stage  # lazy: see the module docstring

    raise typer.Exit(demo_stage.main(list(ctx.args)))


experiment_app = typer.Typer(help="Whole experiments made of stage calls (`hev experiment reproduce --help`).",
                             no_args_is_help=True)
app.add_typer(experiment_app, name="experiment")


@experiment_app.command("reproduce", context_settings=HYDRA_ARGS,
                        help="The seed's experiments end to end (make reproduce): DP, the three agents at our "
                             "and the seed's budgets over seeds, evaluations, multi-trip, ablations, sensitivity, "
                             "peers; results.md/json and figures. Resumes when re-run. "
                             "`hev experiment reproduce --help` for its options.")
def experiment_reproduce(ctx: typer.Context) -> None:
    from hevems_pipelines import reproduce as reproduce_stage  # lazy: see the module docstring

    raise typer.Exit(reproduce_stage.main(list(ctx.args)))


@experiment_app.command("humanlike", context_settings=HYDRA_ARGS,
                        help="Does a driver's own history help? Per held-out household, the SDP from its own "
                             "earlier trips vs from every other household's, judged on its later trips: "
                             "humanlike.md/json and a figure (docs/sdp.md). `hev experiment humanlike --help`.")
def experiment_humanlike(ctx: typer.Context) -> None:
    from hevems_pipelines import humanlike as humanlike_stage  # lazy: see the module docstring

    raise typer.Exit(humanlike_stage.main(list(ctx.args)))


@experiment_app.command("fleet", context_settings=HYDRA_ARGS,
                        help="Every method of `hev eval` (dp, rule, ecms, sdp, the deployed policies) on every trip "
                             "of a catalog (the shipped one by default): fleet.md/json, fleet.png, the trips where "
                             "a learned policy loses to the rule or A-ECMS (docs/eval.md). Resumes when re-run. "
                             "`hev experiment fleet --help` for its options.")
def experiment_fleet(ctx: typer.Context) -> None:
    from hevems_pipelines import fleet as fleet_stage  # lazy: see the module docstring

    raise typer.Exit(fleet_stage.main(list(ctx.args)))


@app.command("report", context_settings=HYDRA_ARGS, help="Rebuild report.md of an eval run from stored runs.")
def report(ctx: typer.Context) -> None:
    from hevems_pipelines import report as report_stage  # lazy: see the module docstring

    report_stage.cli(list(ctx.args))


@app.command("runs")
def runs(repair: bool = typer.Option(False, "--repair", help="record the pending journals, mark the orphaned "
                                     "runs KILLED")) -> None:
    """List background-tracked runs not in MLflow yet and MLflow runs still RUNNING; --repair
    records the journals whose recorder is gone and marks runs whose process is gone KILLED."""
    from hevems_pipelines import runs as runs_stage  # lazy: see the module docstring

    raise typer.Exit(runs_stage.main(repair))


@app.command("export")
def export(run_id: str, out: str = typer.Option(None, help="output folder (default exports/RUN_ID)")) -> None:
    """Export a trained actor as TorchScript (and ONNX) with its normalisation baked in."""
    # on demand: export imports torch (~1.5 s)
    module = importlib.import_module("hevems_cli.export")
    module.main(run_id, out)


if __name__ == "__main__":  # pragma: no cover
    app()
