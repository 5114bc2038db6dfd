# hwfet: 766 samples, 765 s, 16.507 km, max 96.4 km/h.
# Source: fastsim 2.1.5 wheel fastsim/resources/cycles/hwfet.csv (see data/cycles/standard/README.txt)
name: hwfet
description: "hwfet standard cycle"
