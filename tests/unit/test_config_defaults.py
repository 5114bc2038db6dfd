"""One source for every default (docs/ARCHITECTURE.md, "Where defaults live"): the typed schemas
(hevems_cli/configs/) hold the defaults; a conf/ YAML file holds only what its option, experiment
or stage changes. A YAML key that restates its schema default is a second source of that default
(the two drift: DQL's eps_decay_fraction was 0.3 in the schema and 0.5 in conf/agent/dql.yaml);
a YAML key the schema does not have is a typo or a stale key.

Each YAML file is read here with yaml.safe_load and its keys looked up in a default-constructed
schema object; the node a file writes to comes from where it lives (`conf/agent/NAME.yaml`: the
agent NAME's schema, `# @package _global_`: the stage's root, ...), listed in `_roots`."""

from __future__ import annotations

import dataclasses
import importlib
from enum import Enum
from pathlib import Path

import pytest
import yaml

from hevems_cli.configs import STAGES, compose_typed
from hevems_cli.configs.common import CycleConfig, VehicleConfig
from hevems_cli.configs.ingest import SourceConfig
from hevems_cli.configs.simulate import RuleControllerConfig
from hevems_cli.configs.split import SplitConfig
from hevems_cli.configs.train import AGENT_SCHEMAS, ExpertConfig
from hevems_cli.paths import CONF_DIR

# conf/ files with no schema: they are the only source of their values (the reproduce profiles,
# read by hevems_cli.reproduce.profile; Hydra's own settings)
NO_SCHEMA = ("hydra/", "reproduce.yaml", "reproduce/")
NOT_CONFIG = ("defaults",)  # the defaults list, Hydra's own key in any file
# the stage a `# @package _global_` file of this folder is applied to
GLOBAL_STAGE = {"experiment": "train", "study": "eval", "ablation": "train", "sensitivity": "train", "controller": "simulate"}
GROUP_SCHEMA = {"vehicle": VehicleConfig, "cycle": CycleConfig, "expert": ExpertConfig,
                "controller": RuleControllerConfig, "ingest/source": SourceConfig, "split": SplitConfig}


def _stage_root(stage: str):
    return importlib.import_module(f"hevems_cli.configs.{stage}").SCHEMA()


def _agent_named_in(stem: str) -> str:
    """The agent an `experiment_agent/EXPERIMENT_AGENT.yaml` is for (the longest name it ends with)."""
    return max((n.value for n in AGENT_SCHEMAS if stem.endswith(f"_{n.value}")), key=len)


def _roots(rel: str, text: str) -> list:
    """The default-constructed schema objects the top-level keys of conf/`rel` are relative to
    (several: the key's default must be the same in each for a restatement)."""
    folder, stem = rel.rpartition("/")[0], Path(rel).stem
    if "# @package _global_" in text:
        return [_stage_root(GLOBAL_STAGE[folder])]
    if folder == "":
        return [_stage_root(stem)] if stem in STAGES else []
    if folder == "agent":
        return [AGENT_SCHEMAS[stem]()]
    if folder == "experiment_agent":  # applied after the experiment: on top of its `agent` keys
        agent = _agent_named_in(stem)
        experiment = yaml.safe_load((CONF_DIR / f"experiment/{stem.removesuffix('_' + agent)}.yaml").read_text())
        return [dataclasses.replace(AGENT_SCHEMAS[agent](), **experiment.get("agent", {}))]
    return [GROUP_SCHEMA[folder]()] if folder in GROUP_SCHEMA else []


def _children(node, key: str) -> list:
    """The schema defaults at `key` below `node`; a stage's `agent` (chosen by agent=NAME) is each
    agent schema's."""
    if not dataclasses.is_dataclass(node) or not any(f.name == key for f in dataclasses.fields(node)):
        return []
    if key == "agent" and type(node).__name__ == "TrainConfig":
        return [schema() for schema in AGENT_SCHEMAS.values()]
    return [getattr(node, key)]


def _same(yaml_value, default) -> bool:
    if isinstance(default, Enum):
        default = default.value
    if isinstance(yaml_value, bool) != isinstance(default, bool):
        return False
    return yaml_value == default


def _findings(mapping: dict, nodes: list, prefix: str) -> list[tuple[str, str]]:
    """(dotted key, "restates the default X" | "is not a schema key") below `nodes`."""
    out = []
    for key, value in mapping.items():
        if not prefix and key in NOT_CONFIG:
            continue
        below = [c for n in nodes for c in _children(n, key)]
        if not below:
            out.append((f"{prefix}{key}", "is not a schema key"))
        elif isinstance(value, dict) and all(dataclasses.is_dataclass(c) for c in below):
            out += _findings(value, below, f"{prefix}{key}.")
        elif all(_same(value, c) for c in below):
            out.append((f"{prefix}{key}", f"restates the schema default {value!r}"))
    return out


def _schema_files() -> list[str]:
    rels = sorted(p.relative_to(CONF_DIR).as_posix() for p in CONF_DIR.rglob("*.yaml"))
    return [r for r in rels if not r.startswith(NO_SCHEMA)]


def duplicated_defaults() -> list[str]:
    """One line per conf/ key that restates its schema default or is no schema key."""
    problems = []
    for rel in _schema_files():
        text = (CONF_DIR / rel).read_text(encoding="utf-8")
        mapping = yaml.safe_load(text) or {}
        roots = _roots(rel, text)
        if "/" not in rel or "# @package _global_" in text:  # a stage's or a global file: Hydra's under `hydra`
            mapping = {k: v for k, v in mapping.items() if k != "hydra"}
        problems += [f"conf/{rel}: {key} {what}" for key, what in _findings(mapping, roots, "")]
    return problems


def test_every_conf_file_is_mapped_to_its_schema():
    """A new folder or stage file needs its schema in `_roots` (else its keys go unchecked)."""
    unmapped = [rel for rel in _schema_files()
                if not _roots(rel, (CONF_DIR / rel).read_text(encoding="utf-8"))]
    assert unmapped == []


def test_no_conf_key_restates_a_schema_default_or_is_unknown():
    problems = duplicated_defaults()
    assert problems == [], f"{len(problems)} conf/ keys:\n" + "\n".join(problems)


# The values in force before conf/ stopped restating the schema (each was a line of conf/ then):
# composing must still give them. DQL's eps_decay_fraction was 0.3 in the schema but 0.5 in
# conf/agent/dql.yaml, and 0.5 was in force (docs/train.md says so): the schema says 0.5 now.
STANDARD = ("cltc_p", "ftp75", "hwfet", "japan_10_15", "la92", "nedc", "nycc", "sc03", "udds", "us06",
            "wltc_class3a", "wltc_class3b")
SEGMENT = {"segment.trip_gap_s": 300.0, "segment.standstill_s": 600.0, "segment.standstill_speed_mps": 0.3,
           "segment.idle_keep_s": 10.0, "segment.min_duration_s": 60.0, "segment.min_distance_km": 0.1}
IN_FORCE = [
    ("train", ["agent=bc"], {"agent.name": "bc"}),
    ("train", ["agent=ddpg"], {"agent.name": "ddpg", "agent.noise": "gaussian", "agent.noise_std": 0.2,
                               "agent.noise_std_final": 0.05}),
    ("train", ["agent=ddpg_expert"], {
        "agent.name": "ddpg_expert", "agent.expert_eps0": 1.0, "agent.expert_eps_base": 0.001,
        "agent.expert_eps_decay": True, "agent.expert_noise_std": 0.25, "agent.expert_preload": True,
        "agent.bc_weight": 1.0, "expert.source": "dp"}),
    ("train", ["agent=dql"], {"agent.name": "dql", "agent.n_actions": 24, "agent.eps_start": 1.0,
                              "agent.eps_end": 0.02, "agent.eps_decay_fraction": 0.5, "agent.double_q": True}),
    ("train", ["expert=logged"], {"expert.source": "logged", "expert.channel": "p_engine_w"}),
    ("simulate", ["controller=ecms"], {
        "controller.name": "ecms", "ecms.lambda0_source": "vehicle", "ecms.k_p": 2000.0, "ecms.soc_low": 0.5,
        "ecms.soc_high": 0.7, "ecms.k_window": 20000.0, "ecms.hard_window": False, "ecms.grid_step_w": 250.0}),
    ("simulate", ["controller=rule"], {"controller.name": "rule", "controller.p_on_w": 5000.0,
                                       "controller.soc_low": 0.55, "controller.soc_target": 0.6,
                                       "controller.k_soc_w": 20000.0}),
    ("simulate", ["cycle=catalog"], {"cycle.kind": "catalog", "cycle.trip_id": None,
                                     "cycle.catalog_dir": "data/catalog"}),
    ("simulate", ["cycle=cycle1"], {"cycle.kind": "catalog", "cycle.catalog_dir": "data/catalog"}),
    ("simulate", ["cycle=cycle2"], {"cycle.kind": "catalog", "cycle.catalog_dir": "data/catalog"}),
    ("simulate", ["cycle=file"], {"cycle.kind": "file", "cycle.path": None}),
    *[("dp", [f"cycle={c}"], {"cycle.name": c, "cycle.kind": "standard"}) for c in STANDARD],
    ("dp", ["vehicle=prius"], {"vehicle.name": "prius", "vehicle.maps_dir": "data/maps/prius_thsii_lian",
                               "vehicle.battery_model": "constant", "vehicle.battery_voc_v": 200.0,
                               "vehicle.battery_r0_ohm": 0.25, "vehicle.battery_capacity_ah": 8.1}),
    ("dp", ["vehicle=prius_battery_table"], {"vehicle.maps_dir": "data/maps/prius_thsii_lian",
                                             "vehicle.battery_model": "table",
                                             "vehicle.battery_table_file": "battery_Voc_R_vs_SoC.csv"}),
    ("dp", ["vehicle=prius_jpn_advisor"], {  # the ADVISOR scalars (data/maps/prius_jpn_advisor)
        "vehicle.wheel_radius_m": 0.287, "vehicle.final_drive_ratio": 3.93, "vehicle.ring_teeth": 78,
        "vehicle.sun_teeth": 30, "vehicle.engine_speed_min_rpm": 1000.0, "vehicle.mg2_speed_max_rpm": 6000.0,
        "vehicle.fuel_lhv_jpg": 42600.0}),
    ("ingest", [], {"input": None, "output": "data/catalog"}),
    ("ingest", ["source=can10hz"], {
        "source.name": "can10hz", "source.input": "data/raw/can10hz_sample", "source.patterns": ["*.xlsx", "*.csv"],
        "source.recursive": True, "source.vehicle_id_from": "stem_prefix", "source.time.column": "Timestamp",
        "source.time.kind": "datetime", "source.required": ["speed_mps"], "source.segment.repair_max_s": 10.0,
        **{f"source.{k}": v for k, v in SEGMENT.items()}}),
    ("ingest", ["source=cmap"], {
        "source.recursive": True, "source.time.column": "timestamp", "source.time.kind": "datetime",
        "source.required": ["speed_mps"], "source.segment.repair_max_s": 300.0,
        **{f"source.{k}": v for k, v in SEGMENT.items()}}),
    # the seed's settings (Chen et al., Sec. 3.3 and Eq. 10-12; conf/experiment/paper.yaml's header)
    *[("train", ["experiment=paper", f"agent={a}"], {
        "agent.lr_critic": 0.001, "agent.gamma": 0.95, "agent.memory_size": 2000, "agent.batch_size": 64,
        "env.features": ["speed", "accel", "soc"], "env.shaping": "none", "env.action": "power",
        "train.episodes": 1000, "agent.p_on_min_w": 5000.0 if a.startswith("ddpg") else 0.0,
        **({"agent.lr_actor": 0.001} if a != "dql" else {}),
        **({"agent.action_low_w": -6000.0} if a.startswith("ddpg") else {}),
        **({"agent.expert_eps0": 1.0, "agent.expert_eps_base": 0.001} if a == "ddpg_expert" else {})})
      for a in ("ddpg", "ddpg_expert", "dql", "bc")],
]


def _at(cfg, key: str):
    for part in key.split("."):
        cfg = getattr(cfg, part)
    return cfg


@pytest.mark.parametrize(("stage", "overrides", "values"), IN_FORCE,
                         ids=[" ".join([s, *o]) for s, o, _ in IN_FORCE])
def test_the_values_in_force_stay(stage, overrides, values):
    cfg = compose_typed(stage, overrides)
    wrong = {k: _at(cfg, k) for k, v in values.items() if not _same(v, _at(cfg, k))}
    assert wrong == {}


def test_source_all_loads_each_source_with_the_same_values_as_choosing_it():
    """`source=all` reads conf/ingest/source/NAME.yaml on its own (ingest.batch.load_source)."""
    from hevems_cli.ingest.batch import load_source

    for name in ("cmap", "can10hz"):
        assert load_source(name) == compose_typed("ingest", [f"source={name}"]).source, name
