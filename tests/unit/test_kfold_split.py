"""k-fold leave-households-out splits (hevems_cli.splits, conf/split/kfold_households.yaml): the
invariants of cross-validation, checked on the shipped catalog and on a synthetic one."""

from __future__ import annotations

import dataclasses

import pytest

from hevems_cli.catalog import read_catalog
from hevems_cli.configs.split import SplitConfig
from hevems_cli.errors import HevError
from hevems_cli.evaluation.households import household_of
from hevems_cli.splits import assign_folds, kfold_trips, split_trips
from tests.tiny_catalog import make_catalog


def _household_of_trip(catalog) -> dict[str, str]:
    return {str(r.trip_id): household_of(r.vehicle_id) for r in catalog.itertuples(index=False)}


def _check_partition(catalog, cfg: SplitConfig) -> None:
    hh = _household_of_trip(catalog)
    folds = [kfold_trips(catalog, dataclasses.replace(cfg, fold=f)) for f in range(cfg.k)]
    held = [set(s.held_out_households) for s in folds]
    everyone = set().union(*held)
    assert sum(len(h) for h in held) == len(everyone)  # pairwise disjoint: each household in one fold
    assert max(map(len, held)) - min(map(len, held)) <= 1  # balanced to one household
    for s, h in zip(folds, held, strict=True):
        assert set(s.train_households) == everyone - h  # the other folds' households train
        assert s.held_out and s.train
        assert {hh[t] for t in s.held_out} <= h  # held-out trips come from the fold's households only
        assert not {hh[t] for t in s.train} & h  # no training trip from a held-out household
        assert not set(s.train) & set(s.held_out)
    assert {hh[t] for s in folds for t in s.held_out} == everyone  # every household is held out once


@pytest.mark.parametrize("k", [2, 3, 5])
def test_folds_partition_the_shipped_households(k):
    _check_partition(read_catalog("data/catalog"), SplitConfig(k=k))


@pytest.mark.parametrize("seed", [0, 1])
def test_folds_partition_a_synthetic_catalog(tmp_path, seed):
    catalog = read_catalog(make_catalog(tmp_path, households=7))
    _check_partition(catalog, SplitConfig(k=3, seed=seed, sources=["tiny"], min_duration_s=10,
                                          trips_per_vehicle_train=2, trips_per_vehicle_held_out=1))


def test_assignment_is_deterministic_and_ignores_row_order():
    catalog = read_catalog("data/catalog")
    cfg = SplitConfig(k=3, fold=1)
    shuffled = catalog.sample(frac=1.0, random_state=7).reset_index(drop=True)
    assert kfold_trips(catalog, cfg) == kfold_trips(shuffled, cfg)
    # the order is sha256's of "seed:household": computed here independently of the module
    import hashlib

    hs = ["b", "a", "c", "d", "e"]
    order = sorted(hs, key=lambda h: hashlib.sha256(f"0:{h}".encode()).hexdigest())
    assert assign_folds(hs, 2, 0) == {h: i % 2 for i, h in enumerate(order)}


def test_trip_rule_first_n_usable_by_start_time(tmp_path):
    catalog = read_catalog(make_catalog(tmp_path, households=4, trips=3))
    s = kfold_trips(catalog, SplitConfig(k=2, sources=["tiny"], min_duration_s=10, trips_per_vehicle_train=2,
                                         trips_per_vehicle_held_out=1))
    vehicles = {t.split("_")[1] + "_" + t.split("_")[2] for t in s.train}
    assert len(s.train) == 2 * len(vehicles)  # 2 of each training vehicle's 3 trips: the first two days
    assert all(not t.endswith("0112T0800") for t in s.train)
    assert all(t.endswith("0110T0800") for t in s.held_out)


def test_keys_tell_folds_and_rules_apart():
    a, b = SplitConfig(k=3, fold=0), SplitConfig(k=3, fold=1)
    ka, kb = kfold_trips(read_catalog("data/catalog"), a).key, kfold_trips(read_catalog("data/catalog"), b).key
    assert ka != kb and ka.split(".")[2] == kb.split(".")[2]  # one study: the same rule hash
    assert kfold_trips(read_catalog("data/catalog"), dataclasses.replace(a, seed=1)).key != ka


def test_bad_splits_are_one_line():
    with pytest.raises(HevError, match="split.fold"):
        SplitConfig(k=3, fold=3)
    with pytest.raises(HevError, match="split.k"):
        SplitConfig(k=1)
    with pytest.raises(HevError, match="only 15 households|only 14 households"):
        split_trips(SplitConfig(k=40))
