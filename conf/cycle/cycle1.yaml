# cycle1, the TRAINING cycle: a real-world CMAP trip (household vehicle 4113492_1, 2007-05-17 08:02:02,
# Chicago region): 1814 samples, 1813 s, 17.868 km, mean 35.5 km/h, max 103.6 km/h, idle 9 %;
# stop-and-go urban driving with a suburban arterial stretch near 100 km/h. 7 GPS drop-outs
# (100 s in all, longest 28 s) repaired by interpolation. Ingested by `hev ingest` into data/catalog.
name: cycle1
kind: catalog
trip_id: cmap_4113492_1_20070517T080202
description: "CMAP trip 4113492_1 2007-05-17 08:02, mixed urban/suburban, 1813 s, 17.9 km (training cycle)"
