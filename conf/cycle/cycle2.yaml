# cycle2, the UNSEEN cycle: a real-world CMAP trip of another vehicle (4116813_2, 2007-04-05 15:12:00):
# 1856 samples, 1855 s, 27.739 km, mean 53.8 km/h, max 85.9 km/h, idle 6 %; suburban
# stop-and-go with urban stretches. 1 GPS drop-out (21 s) repaired. Ingested by `hev ingest`.
name: cycle2
kind: catalog
trip_id: cmap_4116813_2_20070405T151200
description: "CMAP trip 4116813_2 2007-04-05 15:12, suburban/urban, 1855 s, 27.7 km (unseen cycle)"
