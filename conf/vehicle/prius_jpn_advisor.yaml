# NREL ADVISOR 2003 first-generation Japanese Prius (THS-I, 1997-2000), tables in
# data/maps/prius_jpn_advisor (provenance: data/maps/README.txt; choices and gaps: docs/vehicles.md).
# "scalars" below = data/maps/prius_jpn_advisor/vehicle_driveline_scalars.csv.
name: prius_jpn_advisor
maps_dir: data/maps/prius_jpn_advisor
map_format: advisor
mass_kg: 1368.0             # scalars veh_mass: PRIUS_JPN_defaults_in.m override (VEH_PRIUS_JPN.m default 1286)
rolling_coeff: 0.009        # scalars wh_1st_rrc (WH_PRIUS_JPN.m); wh_2nd_rrc = 0
drag_coeff: 0.3             # scalars veh_CD (VEH_PRIUS_JPN.m)
frontal_area_m2: 1.746      # scalars veh_FA (VEH_PRIUS_JPN.m)
air_density_kgpm3: 1.2      # scalars veh_air_density (VEH_PRIUS_JPN.m)
gravity_mps2: 9.81          # scalars veh_gravity (VEH_PRIUS_JPN.m)
# FC_PRIUS_JPN.m says 43 kW @ 4000 rpm; its max-torque table gives 75.2 lb-ft x 1.356 = 101.97 N*m at
# 4000 rpm = 42.71 kW, the most the engine can deliver inside [1000, 4000] rpm.
engine_power_max_w: 42700.0
# The same as the schema's (THS-II) defaults, so not restated here (tests/unit/test_vehicle_advisor.py checks
# the composed values against the scalars): wheel_radius_m (scalars wh_radius, WH_PRIUS_JPN.m),
# final_drive_ratio (fd_ratio, TX_PRIUS_CVT_JPN.m), ring_teeth and sun_teeth (tx_pg_r, tx_pg_s),
# engine_speed_min_rpm (lowest speed of the FC_PRIUS_JPN fuel map; PTC idles at 1200 rpm),
# mg2_speed_max_rpm (top speed of MC_PRIUS_JPN_max_torque.csv and of its efficiency map) and
# fuel_lhv_jpg (fc_fuel_lhv, FC_PRIUS_JPN.m).
engine_speed_max_rpm: 4000.0  # top of the fuel map; PTC_PRIUS_JPN.m cs_max_fc_spd = 4000 rpm
mg1_speed_max_rpm: 5500.0   # PTC_PRIUS_JPN.m cs_max_gc_spd = +-5500 rpm (= GC map's speed range)
battery_model: table        # ESS_NIMH6 V_oc(SoC), R_dis(SoC), R_chg(SoC), x ess_module_num (scalars: 40)
battery_table_file: ESS_NIMH6_module_Voc_R_vs_SoC.csv
battery_capacity_ah: 6.0    # ESS_NIMH6.m ess_max_ah_cap (CSV comment header)
# used only if battery_model=constant is chosen: the pack table at SoC 0.6 (40 x 7.7294 V, 40 x 0.0269 ohm)
battery_voc_v: 309.176
battery_r0_ohm: 1.076
# NOT in the shipped tables: derived from ESS_NIMH6.m's module voltage limits ess_min_volts = 6 V and
# ess_max_volts = 9 V (x 40 = 240 V / 360 V, read in the public ADVISOR mirror named in README.txt) at
# SoC 0.6: discharge 240 V x (309.176 - 240) / 1.076 = 15.43 kW, charge 360 V x (360 - 309.176) / 0.792
# = 23.10 kW. The model's limits are constants; ADVISOR's voltage limits vary with SoC (docs/vehicles.md).
battery_p_discharge_max_w: 15400.0
battery_p_charge_max_w: 23100.0
accessory_power_w: 700.0    # scalars acc_elec_pwr (ACC_PRIUS_JPN.m), constant electrical load
fuel_density_kgpl: 0.749    # scalars fc_fuel_den = 749 g/L (FC_PRIUS_JPN.m)
