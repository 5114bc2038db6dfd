# nycc: 599 samples, 598 s, 1.898 km, max 44.6 km/h.
# Source: sateesh12/impact-of-uc-on-li-ion@d8096cb advisor/data/drive_cycle/CYC_NYCC.mat (see data/cycles/standard/README.txt)
name: nycc
description: "nycc standard cycle"
