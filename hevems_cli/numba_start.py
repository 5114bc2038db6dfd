"""Numba's start-up without its SciPy probe, for a short process such as `hev dp`.

The first call of any jitted function (even one loaded from numba's on-disk cache) imports numba's
numpy support, whose `numba.np.arraymath` imports `scipy.linalg.cython_blas` at import time only to
set a flag (`_HAVE_BLAS`): `scipy.linalg` costs ~0.2 s of CPU, a seventh of `hev dp cycle=udds`,
for kernels that use no linear algebra. `skip_blas_probe()` imports that module once with SciPy
hidden, so the flag is False and SciPy is never loaded. What that changes: nothing for our kernels
(none calls np.dot, np.linalg, np.correlate or np.convolve); and np.dot / np.linalg in a kernel
compiled later in the same process still work (they import SciPy themselves when compiled,
tests/integration/test_startup.py); only np.correlate / np.convolve on floats would take numba's plain loop
instead of BLAS.
"""

from __future__ import annotations

import sys


def skip_blas_probe() -> bool:
    """Import numba's numpy support with SciPy hidden (True), unless it or scipy.linalg is loaded
    already (False: nothing left to save). `import numba` itself imports the bare `scipy` package
    (a version check, cheap); it is put back as it was."""
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return False
    import numba  # noqa: F401  (its own `import scipy` first, outside the block)

    saved = sys.modules.get("scipy")
    sys.modules["scipy"] = None  # `import scipy.x` raises ImportError while this is set (Python's import system)
    try:
        import numba.np.arraymath  # noqa: F401  (the probe sees no SciPy: _HAVE_BLAS = False)
    finally:
        if saved is None:
            del sys.modules["scipy"]
        else:
            sys.modules["scipy"] = saved
    return True
