# us06: 601 samples, 600 s, 12.888 km, max 129.2 km/h.
# Source: fastsim 2.1.5 wheel fastsim/resources/cycles/us06.csv (see data/cycles/standard/README.txt)
name: us06
description: "us06 standard cycle"
