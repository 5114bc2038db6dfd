# Any CSV/Parquet with time_s and speed_mps|speed_kmh|speed_mph: cycle=file cycle.path=PATH
name: file
kind: file
