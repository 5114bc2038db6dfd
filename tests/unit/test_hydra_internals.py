"""pipelines/hydra_internals.py: the installed Hydra has every private part the stage runner uses,
with the parameters it passes; a Hydra without one fails in one error naming the part and the
installed version (not an AttributeError deep in a stage)."""

from __future__ import annotations

import hydra
import pytest

from hevems_pipelines import hydra_internals


def test_the_installed_hydra_has_every_internal_we_use():
    hydra_internals.check_compatible()
    for key in hydra_internals.USED:
        assert hydra_internals.internal(key) is not None


def test_every_internal_the_runner_calls_is_listed_and_checked():
    """The list names the private symbols the runner calls (a symbol used but not listed would
    escape the check): each of Hydra.run's steps that run_single re-does."""
    names = {f"{u.module}.{u.name}" for u in hydra_internals.USED.values()}
    assert {"hydra._internal.hydra.Hydra.create_main_hydra2", "hydra._internal.hydra.Hydra.compose_config",
            "hydra._internal.utils.create_config_search_path", "hydra._internal.utils.run_and_report",
            "hydra._internal.callbacks.Callbacks", "hydra.core.utils.run_job"} <= names
    assert all(u.why for u in hydra_internals.USED.values())


def test_a_missing_internal_fails_loudly_naming_it_and_the_version(monkeypatch):
    import hydra._internal.utils as utils

    monkeypatch.delattr(utils, "run_and_report")
    with pytest.raises(hydra_internals.HydraIncompatible) as err:
        hydra_internals.check_compatible()
    msg = str(err.value)
    assert "hydra._internal.utils.run_and_report is missing" in msg
    assert f"Hydra {hydra.__version__}" in msg
    assert "create_config_search_path" not in msg  # only what fails is named


def test_a_changed_signature_fails_loudly(monkeypatch):
    from hydra._internal.hydra import Hydra

    def compose_config(self, config_name, overrides, run_mode):  # with_log_configuration dropped
        raise AssertionError("never called by the check")

    monkeypatch.setattr(Hydra, "compose_config", compose_config)
    with pytest.raises(hydra_internals.HydraIncompatible, match=r"Hydra\.compose_config does not take .*with_log_configuration"):
        hydra_internals.check_compatible()


def test_a_missing_module_fails_loudly(monkeypatch):
    monkeypatch.setitem(hydra_internals.USED, "gone", hydra_internals.Internal("hydra._internal.no_such_module", "f", 0, (), "a test"))
    with pytest.raises(hydra_internals.HydraIncompatible, match=r"hydra\._internal\.no_such_module\.f is missing"):
        hydra_internals.check_compatible()
