# udds: 1370 samples, 1369 s, 11.990 km, max 91.3 km/h.
# Source: fastsim 2.1.5 wheel (PyPI) fastsim/resources/cycles/udds.csv; identical to NREL/fastsim@bd9111b python/fastsim/resources/cycles/udds.csv (see data/cycles/standard/README.txt)
description: "udds standard cycle"
