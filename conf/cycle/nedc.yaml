# nedc: 1181 samples, 1180 s, 11.013 km, max 120.0 km/h.
# Source: wltp 0.1.2a0 wheel (PyPI, JRC) wltp/cycles/nedc.py cycle_data()["cycle"] (1180 values = t 1..1180 s), t=0 sample prepended (see data/cycles/standard/README.txt)
name: nedc
description: "nedc standard cycle"
