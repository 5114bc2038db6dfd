# @package _global_
# The seed's other battery voltage: Table 1 gives V_oc 150 V, its Sec. 2.2 a nominal 200 V (ours: 200 V).
# hev train|eval +sensitivity=voc150
vehicle:
  battery_voc_v: 150.0
