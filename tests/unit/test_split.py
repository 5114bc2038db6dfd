"""The leave-vehicles-out split (conf/split/leave_vehicles_out.yaml) against its stated rule and the
catalog, and `experiment=multitrip` against the split: no held-out trip may come from a household
that any training trip comes from, or the generalisation result measures nothing."""

from pathlib import Path

import pandas as pd
import yaml

from hevems_cli.configs import compose_typed

ROOT = Path(__file__).resolve().parents[2]
SPLIT = yaml.safe_load((ROOT / "conf/split/leave_vehicles_out.yaml").read_text())
CATALOG = pd.read_parquet(ROOT / "data/catalog/catalog.parquet").set_index("trip_id")


def _household(trip_id: str) -> str:
    return CATALOG.loc[trip_id, "vehicle_id"].split("_")[0]


def test_every_trip_is_a_cmap_trip_of_the_catalog():
    for trip in SPLIT["train"] + SPLIT["held_out"]:
        assert trip in CATALOG.index, trip
        assert CATALOG.loc[trip, "source"] == "cmap", trip


def test_households_are_disjoint_and_held_out_as_stated():
    train_households = {_household(t) for t in SPLIT["train"]}
    held_households = {_household(t) for t in SPLIT["held_out"]}
    assert not train_households & held_households
    assert held_households == set(SPLIT["held_out_households"])


def test_the_issue_s_minimum_size_and_the_named_cycles():
    # issue 11: at least 20 trips of at least 8 vehicles for training
    train = SPLIT["train"]
    assert len(set(train)) == len(train) >= 20
    assert CATALOG.loc[train, "vehicle_id"].nunique() >= 8
    # cycle1 trains; cycle2, trip A and trip B (docs/train.md) are held out
    assert "cmap_4113492_1_20070517T080202" in train
    for trip in ("cmap_4116813_2_20070405T151200", "cmap_4114555_1_20070531T151938",
                 "cmap_4116728_1_20070405T165334"):
        assert trip in SPLIT["held_out"]


def test_the_training_rule_selects_exactly_the_listed_trips():
    cmap = CATALOG[CATALOG["source"] == "cmap"].reset_index()
    cmap["household"] = cmap["vehicle_id"].str.split("_").str[0]
    eligible = cmap[~cmap["household"].isin(SPLIT["held_out_households"])
                    & cmap["duration_s"].between(400, 1900)]
    chosen = eligible.sort_values(["vehicle_id", "start_time"]).groupby("vehicle_id").head(3)
    assert list(chosen["trip_id"]) == SPLIT["train"]


def test_experiment_multitrip_trains_on_the_split():
    cfg = compose_typed("train", ["experiment=multitrip"])
    assert list(cfg.train.cycles) == SPLIT["train"]
