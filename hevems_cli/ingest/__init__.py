"""`hev ingest`: field logs (10 Hz CAN/GPS .xlsx, 1 Hz CSV) -> validated 1 s Parquet trips + catalog.

One module per job: readers (files -> SI arrays), validate (order, duplicates, impossible values,
unit consistency), segment (trips), resample (1 s, time-averaged), process (one file end to end),
store (the catalog folder, idempotent and atomic), generate (synthetic 10 Hz logs), groundtruth
(segmentation against the CMAP survey's trips.csv). See docs/ingest.md.
"""
