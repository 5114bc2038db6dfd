# As prius, with V_oc(SoC) and R(SoC) (discharge/charge) from battery_Voc_R_vs_SoC.csv.
name: prius_battery_table
battery_model: table
