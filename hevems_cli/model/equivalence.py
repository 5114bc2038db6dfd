"""What stored charge is worth in fuel: the equivalence factor of ECMS-type controllers and of the
reward shaping, from vehicle data only (no DP, no training)."""

from __future__ import annotations

import numpy as np

from hevems_cli.model.powertrain import engine_operating_point


def engine_g_per_soc(pt) -> float:
    """Fuel (g) worth one unit of SoC at the engine's best efficiency: Q * V_oc / (eta_max * LHV),
    eta_max from the lowest BSFC on the optimal operating line (vehicle data only, no DP)."""
    pe = np.arange(1000.0, pt.pe_max_w + 1.0, 100.0)
    bsfc_gpkwh = min(engine_operating_point(pt, p)[2] * 3.6e6 / p for p in pe)
    eta = 3.6e6 / (bsfc_gpkwh * pt.fuel_lhv_jpg)
    voc = float(np.mean(pt.bt_voc_v)) if pt.battery_table else pt.voc_v
    return float(pt.q_as * voc / (eta * pt.fuel_lhv_jpg))
