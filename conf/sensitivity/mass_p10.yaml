# @package _global_
# Vehicle mass +10 % (1325 kg -> 1457.5 kg). hev train|eval +sensitivity=mass_p10
vehicle:
  mass_kg: 1457.5
