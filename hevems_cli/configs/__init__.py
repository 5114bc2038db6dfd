"""Structured configs. Each stage's schema lives in `hevems_cli.configs.<stage>` and is stored in
the ConfigStore under the group `schema` (so schemas never show up as choices of a real group);
YAML under `conf/` only chooses values."""

from __future__ import annotations

import importlib

from hydra.core.config_store import ConfigStore

STAGES = ("simulate", "ingest", "dp", "train", "eval")
_registered = False


def register_configs() -> None:
    global _registered
    if _registered:
        return
    cs = ConfigStore.instance()
    for stage in STAGES:
        module = importlib.import_module(f"hevems_cli.configs.{stage}")
        cs.store(group="schema", name=stage, node=module.SCHEMA)
    _registered = True
