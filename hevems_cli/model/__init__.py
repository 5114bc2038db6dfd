"""The power-split powertrain model (SPEC §2): numba kernels plus array-level wrappers."""
