"""`hev ingest`: field logs (10 Hz CAN/GPS .xlsx, 1 Hz CSV) -> validated 1 s Parquet trips + catalog.

One module per job: readers (files -> SI arrays), validate (order, duplicates, impossible values,
unit consistency), segment (trips), resample (1 s, time-averaged), process (one file end to end),
store (writing the catalog folder: idempotent, atomic, locked), batch (a whole ingest as a library
call: `run_ingest`, `ingest_direct`, `load_source`). See docs/ingest.md.
"""
