"""Typed config nodes shared by every stage (Hydra structured configs)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class VehicleConfig:
    """A power-split vehicle: seed Table 1 scalars plus the component maps in `maps_dir`."""

    name: str = "prius"
    maps_dir: str = "data/maps/prius_thsii_lian"
    # layout of maps_dir: "thsii" (prius_thsii_lian tables) | "advisor" (NREL ADVISOR tables, see
    # hevems_cli/model/advisor_maps.py and docs/vehicles.md)
    map_format: str = "thsii"
    mass_kg: float = 1325.0
    rolling_coeff: float = 0.012
    drag_coeff: float = 0.26
    frontal_area_m2: float = 2.16
    air_density_kgpm3: float = 1.225
    gravity_mps2: float = 9.8
    wheel_radius_m: float = 0.287
    final_drive_ratio: float = 3.93  # ring gear -> wheel
    ring_teeth: int = 78
    sun_teeth: int = 30
    engine_power_max_w: float = 57000.0
    engine_speed_min_rpm: float = 1000.0
    engine_speed_max_rpm: float = 4500.0
    mg1_speed_max_rpm: float = 10000.0
    mg2_speed_max_rpm: float = 6000.0
    # "constant": V_oc and r_0 below (seed text); "table": V_oc(SoC), R(SoC) from the maps
    battery_model: str = "constant"
    battery_table_file: str = "battery_Voc_R_vs_SoC.csv"
    battery_capacity_ah: float = 8.1
    battery_r0_ohm: float = 0.25
    battery_voc_v: float = 200.0
    battery_p_discharge_max_w: float = 25000.0
    battery_p_charge_max_w: float = 21000.0
    accessory_power_w: float = 0.0
    soc_min: float = 0.2
    soc_max: float = 0.9
    fuel_lhv_jpg: float = 42600.0
    fuel_density_kgpl: float = 0.74
    # resolution of the optimal operating line computed from the BSFC map at load time
    engine_line_speed_step_rpm: float = 5.0
    engine_line_power_step_w: float = 50.0


@dataclass
class CycleConfig:
    """Which drive cycle: a shipped standard cycle, an ingested trip, or any CSV/Parquet file."""

    name: str = "udds"
    kind: str = "standard"  # standard | catalog | file
    path: str | None = None  # kind=file (or override a standard cycle's file)
    trip_id: str | None = None  # kind=catalog
    catalog_dir: str = "data/catalog"
    description: str = ""


@dataclass
class ProblemConfig:
    """The optimal-control problem every controller is judged on (seed Eq. 10)."""

    soc_initial: float = 0.6
    soc_ref: float = 0.6
    delta: float = 500.0  # weight of the charge-sustaining term, g per SoC^2 per step
    trace_miss: bool = False  # clip an undeliverable demand instead of failing, and count it


@dataclass
class TrackingConfig:
    enabled: bool = True
    uri: str | None = None  # None: $MLFLOW_TRACKING_URI, else sqlite:///<cwd>/mlflow.db
    experiment_prefix: str = "hev"
    run_name: str | None = None
    tags: dict[str, str] = field(default_factory=dict)
