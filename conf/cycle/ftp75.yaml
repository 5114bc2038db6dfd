# ftp75: 1875 samples, 1874 s, 17.770 km, max 91.3 km/h.
# Source: derived: UDDS (fastsim) 0..1369 s + UDDS 1..505 s appended (bag 3 = bag 1), hot-soak omitted; same recipe as ADVISOR CYC_FTP.m minus the 600 s soak (see data/cycles/standard/README.txt)
name: ftp75
description: "ftp75 standard cycle"
