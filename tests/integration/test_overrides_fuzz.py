"""Random bad overrides fed to every stage through the CLI: always one line `hev STAGE: error: ...`
and exit 2, never a traceback.

The cases come from the stage's own schema (every typed field of the composed config), drawn by a
seeded generator so a failure names a reproducible case: unknown keys, wrong types (text for a
number, a fraction for an integer, a list for a scalar, a non-boolean for a flag), bad enum choices,
unknown config-group options and out-of-range physical values (a field the schema checks > 0 or
>= 0 set below it, an inverted SoC window, an initial SoC outside [0, 1]).

CI draws 15 cases per stage (each a Hydra composition, ~0.3 s); `HEV_FUZZ_CASES=200` draws more
by hand, from the same seeded sequence (the first 15 are CI's)."""

from __future__ import annotations

import dataclasses
import os
import random
import subprocess
import sys
import types
import typing
from enum import Enum
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hevems_cli.cli import app
from hevems_cli.configs import STAGES, compose_typed
from hevems_cli.paths import CONF_DIR

runner = CliRunner()
CASES_PER_STAGE = int(os.environ.get("HEV_FUZZ_CASES", "15"))
SEED = 20261215
# what the schema checks (configs/common.py VehicleConfig.__post_init__): strictly positive ...
VEHICLE_POSITIVE = ("mass_kg", "gravity_mps2", "wheel_radius_m", "final_drive_ratio", "ring_teeth", "sun_teeth",
                    "engine_power_max_w", "engine_speed_max_rpm", "battery_capacity_ah", "battery_r0_ohm",
                    "battery_voc_v", "fuel_lhv_jpg", "fuel_density_kgpl")
# ... and non-negative
VEHICLE_NON_NEGATIVE = ("rolling_coeff", "drag_coeff", "frontal_area_m2", "air_density_kgpm3", "accessory_power_w")


def typed_fields(obj, prefix: str = "") -> list[tuple[str, type]]:
    """(dotted key, annotated type) of every scalar field of a typed config, nested included."""
    out = []
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value, kind = getattr(obj, f.name), hints[f.name]
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            out += typed_fields(value, f"{key}.")
            continue
        args = [a for a in typing.get_args(kind) if a is not type(None)]
        optional = typing.get_origin(kind) in (typing.Union, types.UnionType) and len(args) == 1
        base = args[0] if optional else kind  # `float | None` is a float field
        if base in (int, float, bool) or (isinstance(base, type) and issubclass(base, Enum)):
            out.append((key, base))
    return out


def wrong_value(kind: type, rnd: random.Random) -> str:
    """A value OmegaConf must refuse for a field of type `kind`."""
    word = "".join(rnd.choice("qxzjkv") for _ in range(rnd.randint(3, 8)))
    if kind is bool:
        # not "2": OmegaConf takes any integer as a bool (2 -> True), which is its rule, not ours
        return rnd.choice([word, "0.5", "[true]", "{a: 1}"])
    if kind is int:
        return rnd.choice([word, f"{rnd.uniform(0.1, 9.9):.2f}", "[1,2]", "1e400x"])
    if kind is float:
        return rnd.choice([word, "[1.0,2.0]", "{a: 1}", f"{rnd.randint(1, 9)}..{rnd.randint(1, 9)}"])
    return f"no_such_{word}"  # an Enum


def group_options(group: str) -> set[str]:
    return {p.stem for p in (CONF_DIR / group).glob("*.yaml")}


def bad_cases(stage: str, rnd: random.Random, n: int) -> list[list[str]]:
    typed = compose_typed(stage)
    fields = typed_fields(typed)
    has_vehicle = hasattr(typed, "vehicle")
    groups = [g for g in ("vehicle", "cycle", "agent", "controller", "expert", "experiment")
              if (CONF_DIR / g).is_dir() and g in {f.name for f in dataclasses.fields(typed)} | {"experiment"}
              and (stage == "train" or g != "experiment")]
    makers = ["unknown_key", "unknown_nested_key", "wrong_type"]
    if groups:
        makers.append("bad_group_option")
    if has_vehicle:
        makers += ["physical", "physical"]
    cases = []
    for _ in range(n):
        kind = rnd.choice(makers)
        word = "".join(rnd.choice("qxzjkv") for _ in range(6))
        if kind == "unknown_key":
            cases.append([f"{word}={rnd.randint(0, 99)}"])
        elif kind == "unknown_nested_key":
            node = rnd.choice(sorted({k.split(".")[0] for k, _ in fields if "." in k}))
            cases.append([f"{node}.{word}_{rnd.randint(0, 9)}={rnd.random():.3f}"])
        elif kind == "wrong_type":
            key, t = rnd.choice(fields)
            cases.append([f"{key}={wrong_value(t, rnd)}"])
        elif kind == "bad_group_option":
            group = rnd.choice(groups)
            choice = f"no_such_{word}"
            assert choice not in group_options(group)
            cases.append([f"{group}={choice}"])
        else:
            cases.append(physical_case(rnd))
    return cases


def physical_case(rnd: random.Random) -> list[str]:
    pick = rnd.randrange(4)
    if pick == 0:
        return [f"vehicle.{rnd.choice(VEHICLE_POSITIVE)}={-rnd.uniform(0, 1e4):.3f}"]
    if pick == 1:
        return [f"vehicle.{rnd.choice(VEHICLE_NON_NEGATIVE)}={-rnd.uniform(1e-3, 10):.4f}"]
    if pick == 2:
        lo = rnd.uniform(0.3, 0.9)
        return [f"vehicle.soc_min={lo:.3f}", f"vehicle.soc_max={lo - rnd.uniform(0.01, 0.29):.3f}"]
    return [f"problem.soc_initial={rnd.choice([-1, 1]) * rnd.uniform(1.01, 5):.3f}"]


def _assert_one_line(stage: str, case: list[str], code: int, output: str) -> None:
    lines = [ln for ln in output.splitlines() if ln.strip()]
    errors = [ln for ln in lines if ln.startswith(f"hev {stage}: error: ")]
    assert code == 2 and "Traceback" not in output and len(errors) == 1 and len(lines) == 1, (case, code, output)


@pytest.mark.new_store  # nothing ran: no store was created
@pytest.mark.parametrize("stage", STAGES)
def test_random_bad_overrides_are_one_line_and_exit_2(stage, workdir):
    rnd = random.Random(f"{SEED}-{stage}")
    for case in bad_cases(stage, rnd, CASES_PER_STAGE):
        res = runner.invoke(app, [stage, *case, f"hydra.run.dir={workdir}/out"])
        _assert_one_line(stage, case, res.exit_code, res.output)
    assert not (workdir / "out").exists() and not (workdir / "mlflow.db").exists()  # nothing ran


@pytest.mark.slow
@pytest.mark.parametrize("stage", STAGES)
def test_bad_overrides_in_a_real_process_and_under_multirun(stage, workdir):
    """The same through a fresh `hev` process (stderr, exit status), once plain, once under -m."""
    rnd = random.Random(f"{SEED}-{stage}-process")
    plain, swept = bad_cases(stage, rnd, 2)
    for args in ([*plain], ["-m", *swept]):
        res = subprocess.run([sys.executable, "-m", "hevems_cli.cli", stage, *args], cwd=workdir,
                             capture_output=True, text=True, timeout=120,
                             env={"PYTHONPATH": str(Path(__file__).resolve().parents[2]), "PATH": "/usr/bin:/bin",
                                  "MLFLOW_TRACKING_URI": f"sqlite:///{workdir / 'mlflow.db'}", "HEV_NO_PROGRESS": "1"})
        _assert_one_line(stage, args, res.returncode, res.stderr)
