# As prius, with V_oc(SoC) and R(SoC) (discharge/charge) from battery_Voc_R_vs_SoC.csv.
name: prius_battery_table
maps_dir: data/maps/prius_thsii_lian
battery_model: table
battery_table_file: battery_Voc_R_vs_SoC.csv
