# Toyota Prius THS-II-like power-split HEV: seed Table 1 scalars, maps from data/maps/prius_thsii_lian.
# Every value is the VehicleConfig schema's default (hevems_cli.configs.common; docs/ARCHITECTURE.md, "Where defaults live").
