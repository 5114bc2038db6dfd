# 10 Hz CAN-bus + GPS logger in the seed's field list (.xlsx, one or more sheets, or .csv).
# The shipped files in data/raw/can10hz_sample are SYNTHETIC (hevems_cli/ingest/synthetic.py).
# The SourceConfig schema's defaults are this logger's (hevems_cli.configs.ingest): its name, input,
# patterns, vehicle ids from <vehicle>_<date>.xlsx, the segmentation thresholds; only the rest is here.
description: "10 Hz CAN/GPS logger, seed field list (time, speed, acceleration, distance, GPS, powers, MG torque/speed)"
time:
  column: Timestamp
# "Time [s]" (seconds since logger start) is in the files too but not needed: Timestamp is absolute
columns:
  speed_mps: {column: "Speed [km/h]", unit: km/h}
  accel_mps2: {column: "Acceleration [m/s^2]", unit: m/s2}
  distance_m: {column: "Distance [km]", unit: km}
  lat_deg: {column: "Latitude [deg]", unit: deg}
  lon_deg: {column: "Longitude [deg]", unit: deg}
  p_engine_w: {column: "Engine Power [kW]", unit: kW}
  engine_speed_radps: {column: "Engine Speed [rpm]", unit: rpm}
  engine_torque_nm: {column: "Engine Torque [Nm]", unit: Nm}
  mg1_speed_radps: {column: "MG1 Speed [rpm]", unit: rpm}
  mg1_torque_nm: {column: "MG1 Torque [Nm]", unit: Nm}
  mg2_speed_radps: {column: "MG2 Speed [rpm]", unit: rpm}
  mg2_torque_nm: {column: "MG2 Torque [Nm]", unit: Nm}
  p_mg1_el_w: {column: "MG1 Electric Power [kW]", unit: kW}
  p_mg2_el_w: {column: "MG2 Electric Power [kW]", unit: kW}
  p_battery_w: {column: "Battery Power [kW]", unit: kW}
  soc: {column: "SOC [%]", unit: "%"}
  fuel_rate_gps: {column: "Fuel Rate [g/s]", unit: g/s}
  p_brake_w: {column: "Brake Power [kW]", unit: kW}
