"""Hydra's copy of the ConfigStore at each composition is the store itself (hevems_cli/configs): every
composition gives what Hydra's own deep copy gives, and none changes what the store holds."""

from __future__ import annotations

import copy

import pytest
from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from hevems_cli.configs import STAGES, compose_typed, register_configs

CASES = [("train", ["experiment=smoke", "agent=dql"]), ("train", ["agent=ddpg_expert", "vehicle=prius_jpn_advisor"]),
         ("eval", ["cycle=cycle2"]), ("dp", ["cycle=udds", "dp.soc_step=0.002"]), ("sdp", []),
         ("simulate", ["controller=ecms"]), ("ingest", ["source=can10hz"]), ("validate", [])]


def _store_snapshot() -> dict[str, str]:
    def walk(tree: dict, prefix: str = ""):
        for key, value in tree.items():
            if isinstance(value, dict):
                yield from walk(value, f"{prefix}{key}/")
            else:
                yield f"{prefix}{key}", OmegaConf.to_yaml(value.node)

    return dict(walk(ConfigStore.instance().repo))


def test_a_copy_of_the_store_is_the_store():
    store = ConfigStore.instance()
    assert copy.deepcopy(store) is store
    assert copy.deepcopy({"store": store})["store"] is store


@pytest.mark.parametrize("stage, overrides", CASES, ids=[f"{s}-{i}" for i, (s, _) in enumerate(CASES)])
def test_a_composition_is_what_hydras_own_copy_gives(stage, overrides, monkeypatch):
    shared = compose_typed(stage, overrides)
    monkeypatch.delattr(ConfigStore, "__deepcopy__")  # Hydra's behaviour: the store copied each time
    assert copy.deepcopy(ConfigStore.instance()) is not ConfigStore.instance()
    assert compose_typed(stage, overrides) == shared


def test_compositions_leave_the_store_as_it_was():
    register_configs(STAGES)
    before = _store_snapshot()
    for stage, overrides in CASES:
        compose_typed(stage, overrides)
    assert _store_snapshot() == before
