"""The `split` node of `hev train` and `hev eval`: which catalog trips a run trains on and which it
is scored on (conf/split/NAME.yaml, docs/study.md). None (the default): no split, the stages run
as they always did.

Two kinds, one schema: `k >= 2` is a k-fold leave-households-out split computed from the catalog
(`hevems_cli.splits`: every household in exactly one fold; fold `fold` is held out), `k = 0` the
fixed lists `train` and `held_out` of a file such as conf/split/leave_vehicles_out.yaml."""

from __future__ import annotations

from dataclasses import dataclass, field

from hevems_cli.errors import HevError


@dataclass
class SplitConfig:
    k: int = 0  # >= 2: k-fold leave-households-out; 0: the fixed lists below
    fold: int = 0  # the fold held out, 0..k-1
    seed: int = 0  # salt of the fold assignment (households ordered by sha256 of "seed:household")
    catalog_dir: str = "data/catalog"
    sources: list[str] = field(default_factory=lambda: ["cmap"])  # catalog sources whose trips count
    # which trips of a vehicle are used (the rule of conf/split/leave_vehicles_out.yaml): the first
    # N by start time lasting min_duration_s..max_duration_s, N per side
    trips_per_vehicle_train: int = 3
    trips_per_vehicle_held_out: int = 2
    min_duration_s: float = 400.0
    max_duration_s: float = 2000.0
    # k = 0: the lists themselves
    held_out_households: list[str] = field(default_factory=list)
    train: list[str] = field(default_factory=list)
    held_out: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.k == 1 or self.k < 0:
            raise HevError(f"split.k must be 0 (fixed lists) or >= 2 (k folds), got {self.k}")
        if self.k >= 2 and not 0 <= self.fold < self.k:
            raise HevError(f"split.fold must lie in 0..{self.k - 1} (split.k={self.k}), got {self.fold}")
        for key in ("trips_per_vehicle_train", "trips_per_vehicle_held_out"):
            if getattr(self, key) < 1:
                raise HevError(f"split.{key} must be >= 1, got {getattr(self, key)}")
        if not 0 <= self.min_duration_s <= self.max_duration_s:
            raise HevError(f"split: need 0 <= min_duration_s <= max_duration_s, got "
                           f"{self.min_duration_s}, {self.max_duration_s}")
