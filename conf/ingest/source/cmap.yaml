# CMAP Travel Tracker Survey 2007 GPS logs (data/realworld/cmap): 1 Hz, mph, one CSV per vehicle-day.
# The survey bridges GPS outages up to 5 min inside a trip (its trips.csv distances integrate
# across them), so drop-outs up to trip_gap_s are repaired here too; see docs/ingest.md.
name: cmap
description: "CMAP/NREL TSDC household GPS speed logs, 1 Hz"
input: data/realworld/cmap
patterns: ["20*.csv"]   # day files; trips.csv is the survey's ground truth, not a log
vehicle_id_from: dir    # <sampno>_<vehno>
time:
  format: "%Y-%m-%d %H:%M:%S"
columns:
  speed_mps: {column: speed_mph, unit: mph}
  # despite its name this column is in mph/s: it equals the differenced speed_mph exactly
  # (slope 2.237 = 1/0.44704 against m/s^2, correlation 1.000); the consistency check proves it
  accel_mps2: {column: accel_meters_ps, unit: mph/s}
segment:
  repair_max_s: 300
