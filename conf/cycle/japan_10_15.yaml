# japan_10_15: 661 samples, 660 s, 4.164 km, max 70.0 km/h.
# Source: sateesh12/impact-of-uc-on-li-ion@d8096cb advisor/data/drive_cycle/CYC_1015.mat (54 breakpoints, mph) linearly interpolated to 1 Hz (see data/cycles/standard/README.txt)
name: japan_10_15
description: "japan_10_15 standard cycle"
