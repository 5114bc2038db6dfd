# @package _global_
# Vehicle mass -10 % (1325 kg -> 1192.5 kg). hev train|eval +sensitivity=mass_m10
vehicle:
  mass_kg: 1192.5
