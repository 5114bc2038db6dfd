# sc03: 601 samples, 600 s, 5.761 km, max 88.2 km/h.
# Source: sateesh12/impact-of-uc-on-li-ion@d8096cb advisor/data/drive_cycle/CYC_SC03.mat (NREL ADVISOR 2003 data, variable cyc_mph) (see data/cycles/standard/README.txt)
name: sc03
description: "sc03 standard cycle"
