# wltc_class3a: 1801 samples, 1800 s, 23.194 km, max 131.3 km/h.
# Source: fastsim 2.1.5 wheel fastsim/resources/cycles/wltc_3a.csv (see data/cycles/standard/README.txt)
name: wltc_class3a
description: "wltc_class3a standard cycle"
