"""Structured configs. Each stage's schema lives in `hevems_cli.configs.<stage>` and is stored in
the ConfigStore under the group `schema` (so schemas never show up as choices of a real group);
YAML under `conf/` only chooses values."""

from __future__ import annotations

import importlib

from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from hevems_cli.paths import CONF_DIR

STAGES = ("simulate", "ingest", "dp", "sdp", "train", "eval", "validate")
_registered: set[str] = set()


def _config_store_copy(store: ConfigStore, memo: dict) -> ConfigStore:
    """A deep copy of the ConfigStore singleton is the singleton. Hydra copies its config repository at
    the start of every composition (`CachingConfigRepository`, so that setting up the search path leaves
    the original alone), and with it the store and every schema in it: 40 of a 140 ms composition
    with every stage's schema stored (measured with `compose_typed`; a single `hev` run stores one
    schema, and its copy is smaller). Nothing changes the store during a composition (`ConfigStore.load` hands
    out a copy of the node it holds), and the config sources Hydra makes afresh use the singleton."""
    return store


ConfigStore.__deepcopy__ = _config_store_copy


def register_configs(stages: tuple[str, ...] = STAGES) -> None:
    """Store the schemas of `stages` (default: all). A single run stores only its own stage's:
    each schema costs 15-40 ms to import and store (OmegaConf.structured), of a ~1.5 s `hev dp`."""
    cs = ConfigStore.instance()
    for stage in stages:
        if stage in _registered:
            continue
        module = importlib.import_module(f"hevems_cli.configs.{stage}")
        cs.store(group="schema", name=stage, node=module.SCHEMA)
        _registered.add(stage)


def compose_typed(stage: str, overrides: list[str] | None = None):
    """The typed config of `stage` with `overrides`, composed outside `hev` (tests, benchmarks,
    notebooks): the same YAML and schemas as the CLI."""
    register_configs()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name=stage):
        return OmegaConf.to_object(compose(stage, overrides=list(overrides or [])))
