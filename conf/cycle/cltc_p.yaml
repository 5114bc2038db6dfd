# cltc_p: 1801 samples, 1800 s, 14.480 km, max 114.0 km/h.
# Source: LigeZhao/EC-Window-for-Electric-Vehicles@1624c14 cycles/cltc.csv (FASTSim format) (see data/cycles/standard/README.txt)
name: cltc_p
description: "cltc_p standard cycle"
