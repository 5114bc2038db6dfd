"""Canonical channels (SI names with units in them) and the logger units each may be declared in.

A source maps a logger column onto a canonical name and states the column's unit; conversion to SI
is one multiplication (plus an offset nowhere: no temperatures here). An undeclared or foreign unit
is a config error naming the mapping key, never a silent guess.
"""

from __future__ import annotations

from hevems_cli.errors import InputError

MPH_MPS = 0.44704
RPM_RADPS = 2.0 * 3.141592653589793 / 60.0

# quantity -> {unit: factor to the SI unit of the canonical name}
QUANTITIES: dict[str, dict[str, float]] = {
    "speed": {"m/s": 1.0, "km/h": 1 / 3.6, "mph": MPH_MPS, "kn": 1852.0 / 3600.0},
    "accel": {"m/s2": 1.0, "m/s^2": 1.0, "mph/s": MPH_MPS, "km/h/s": 1 / 3.6, "g": 9.80665},
    "distance": {"m": 1.0, "km": 1000.0, "mi": 1609.344},
    "angle": {"deg": 1.0},
    "power": {"W": 1.0, "kW": 1000.0},
    "fraction": {"1": 1.0, "%": 0.01},
    "angular_speed": {"rad/s": 1.0, "rpm": RPM_RADPS},
    "torque": {"Nm": 1.0},
    "mass_rate": {"g/s": 1.0, "g/h": 1 / 3600.0, "kg/h": 1000.0 / 3600.0},
}

# canonical channel -> quantity
CHANNELS: dict[str, str] = {
    "speed_mps": "speed",
    "accel_mps2": "accel",  # logged: used for the consistency check, then re-derived
    "distance_m": "distance",  # logged: used for the consistency check, then re-derived
    "lat_deg": "angle",
    "lon_deg": "angle",
    "soc": "fraction",
    "p_engine_w": "power",
    "p_battery_w": "power",
    "p_mg1_el_w": "power",
    "p_mg2_el_w": "power",
    "p_brake_w": "power",
    "engine_speed_radps": "angular_speed",
    "engine_torque_nm": "torque",
    "mg1_speed_radps": "angular_speed",
    "mg1_torque_nm": "torque",
    "mg2_speed_radps": "angular_speed",
    "mg2_torque_nm": "torque",
    "fuel_rate_gps": "mass_rate",
}

# logged channels that are only evidence: the trip's own versions are derived from the speed
CHECK_ONLY = ("accel_mps2", "distance_m")


def factor(channel: str, unit: str, source: str) -> float:
    """SI factor of `unit` for `channel`; an unknown channel or unit fails naming the mapping key."""
    if channel not in CHANNELS:
        raise InputError(f"source {source}: columns.{channel}: not a canonical channel "
                         f"(have: {', '.join(CHANNELS)})")
    quantity = CHANNELS[channel]
    units = QUANTITIES[quantity]
    if unit not in units:
        raise InputError(f"source {source}: columns.{channel}.unit: '{unit}' is not a {quantity} unit "
                         f"(use one of {', '.join(units)})")
    return units[unit]


def ratio_hint(ratio: float) -> str:
    """Name the unit slip a wrong ratio most likely is (3.6: m/s vs km/h, 1.609: mph vs km/h ...)."""
    known = {3.6: "km/h vs m/s", 1.609344: "mph vs km/h", 2.236936: "mph vs m/s", 1000.0: "m vs km",
             1.852: "kn vs km/h"}
    for f, what in known.items():
        for r, sign in ((f, ""), (1.0 / f, "1/")):
            if abs(ratio / r - 1.0) < 0.08:
                return f" (about {sign}{f:g}: a {what} mix-up)"
    return ""
