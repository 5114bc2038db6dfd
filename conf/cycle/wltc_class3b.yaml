# wltc_class3b: 1801 samples, 1800 s, 23.266 km, max 131.3 km/h.
# Source: fastsim 2.1.5 wheel fastsim/resources/cycles/wltc_3b.csv; identical (|dv|<1e-7) to JRC wltp 0.1.2a0 wltp/cycles/class3.py class_data_b() (checksum 83758.6 km/h) (see data/cycles/standard/README.txt)
name: wltc_class3b
description: "wltc_class3b standard cycle"
