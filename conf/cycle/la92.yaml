# la92: 1436 samples, 1435 s, 15.797 km, max 108.1 km/h.
# Source: sateesh12/impact-of-uc-on-li-ion@d8096cb advisor/data/drive_cycle/CYC_LA92.mat (see data/cycles/standard/README.txt)
name: la92
description: "la92 standard cycle"
