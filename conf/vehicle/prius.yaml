# Toyota Prius THS-II-like power-split HEV: seed Table 1 scalars, maps from data/maps/prius_thsii_lian.
name: prius
maps_dir: data/maps/prius_thsii_lian
battery_model: constant
battery_voc_v: 200.0
battery_r0_ohm: 0.25
battery_capacity_ah: 8.1
