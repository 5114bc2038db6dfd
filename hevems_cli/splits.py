"""Train / held-out trips of a `split` node (hevems_cli.configs.split; docs/study.md).

k-fold leave-households-out (`k >= 2`): the unit held out is the household (the CMAP vehicle id is
HOUSEHOLD_N; two cars of one household share routes and drivers). Only households with at least
one usable trip (of `sources`, lasting min_duration_s..max_duration_s) take part; they are ordered
by sha256("SEED:HOUSEHOLD") and dealt round-robin, so fold f holds the households of ranks f, f+k,
f+2k, ...: fold sizes differ by at most one household, the assignment is the same on any machine
and in any catalog row order, and `split.seed` draws another one. Per vehicle the first
`trips_per_vehicle_*` usable trips by start time are taken: the fold's own households give the
held-out trips, every other household the training trips. `k = 0`: the split's fixed lists.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import asdict, dataclass

from hevems_cli.errors import HevError
from hevems_cli.evaluation.households import household_of


@dataclass(frozen=True)
class SplitTrips:
    key: str  # tags the runs of this split and fold (`hev.split`): how eval finds a fold's policies
    train: tuple[str, ...]
    held_out: tuple[str, ...]
    held_out_households: tuple[str, ...]
    train_households: tuple[str, ...]


def split_key(cfg) -> str:
    """`k3.fold0.<hash of every other field>`: the same for the folds of one study, different
    for another rule, seed or catalog; `lists.<hash>` for fixed lists."""
    fields = {k: v for k, v in asdict(cfg).items() if k != "fold"}
    digest = hashlib.sha256(json.dumps(fields, sort_keys=True, default=str).encode()).hexdigest()[:10]
    return f"k{cfg.k}.fold{cfg.fold}.{digest}" if cfg.k >= 2 else f"lists.{digest}"


def _usable(catalog, cfg) -> dict[str, list[tuple[str, str]]]:
    """vehicle -> [(start_time, trip_id)] of its usable trips, sorted by time then id."""
    by_vehicle: dict[str, list[tuple[str, str]]] = {}
    sources = {str(s) for s in cfg.sources}
    for r in catalog.itertuples(index=False):
        if str(r.source) in sources and cfg.min_duration_s <= float(r.duration_s) <= cfg.max_duration_s:
            by_vehicle.setdefault(str(r.vehicle_id), []).append((str(r.start_time), str(r.trip_id)))
    return {v: sorted(t) for v, t in sorted(by_vehicle.items())}


def assign_folds(households, k: int, seed: int) -> dict[str, int]:
    """household -> fold: ordered by sha256("seed:household"), dealt round-robin into k folds."""
    order = sorted(set(households), key=lambda h: hashlib.sha256(f"{seed}:{h}".encode()).hexdigest())
    return {h: i % k for i, h in enumerate(order)}


def _take(by_vehicle: dict[str, list[tuple[str, str]]], households: set[str], n: int) -> tuple[str, ...]:
    return tuple(t for v, trips in by_vehicle.items() if household_of(v) in households for _, t in trips[:n])


def kfold_trips(catalog, cfg) -> SplitTrips:
    """The fold `cfg.fold` of the k-fold leave-households-out split of `catalog` (a catalog table)."""
    by_vehicle = _usable(catalog, cfg)
    folds = assign_folds({household_of(v) for v in by_vehicle}, cfg.k, cfg.seed)
    if len(folds) < cfg.k:
        raise HevError(f"split.k={cfg.k}: the catalog {cfg.catalog_dir} has only {len(folds)} households with "
                       f"trips of {cfg.min_duration_s:g}-{cfg.max_duration_s:g} s (sources {list(cfg.sources)})")
    held = {h for h, f in folds.items() if f == cfg.fold}
    rest = set(folds) - held
    return SplitTrips(split_key(cfg), _take(by_vehicle, rest, cfg.trips_per_vehicle_train),
                      _take(by_vehicle, held, cfg.trips_per_vehicle_held_out), tuple(sorted(held)), tuple(sorted(rest)))


def split_trips(cfg) -> SplitTrips:
    """The trips of a `split` node: k folds from the catalog, or the fixed lists (checked disjoint)."""
    if cfg.k >= 2:
        from hevems_cli.catalog import read_catalog  # pandas: only when a split is used

        return kfold_trips(read_catalog(cfg.catalog_dir), cfg)
    if not (cfg.train and cfg.held_out):
        raise HevError("split: k=0 needs the lists split.train and split.held_out (or k >= 2)")
    both = set(cfg.train) & set(cfg.held_out)
    if both:
        raise HevError(f"split: trips both in train and held_out: {sorted(both)[:3]}")
    hh = tuple(str(h) for h in cfg.held_out_households)
    return SplitTrips(split_key(cfg), tuple(map(str, cfg.train)), tuple(map(str, cfg.held_out)), hh, ())


def with_split_cycles(cfg):
    """(a train config whose train.cycles are its split's training trips, the split's trips); the
    config itself and None without a split. Both a split and train.cycles: one line."""
    if cfg.split is None:
        return cfg, None
    if cfg.train.cycles:
        raise HevError("split and train.cycles are both set: a split chooses the training trips itself "
                       "(drop train.cycles, or the experiment that sets it)")
    trips = split_trips(cfg.split)
    if not trips.train or not trips.held_out:
        raise HevError(f"split {trips.key}: {len(trips.train)} training and {len(trips.held_out)} held-out trips; "
                       "both must be non-empty")
    train = dataclasses.replace(cfg.train, cycles=list(trips.train), catalog_dir=cfg.split.catalog_dir)
    return dataclasses.replace(cfg, train=train), trips
