"""softquad: finite-element simulation and control of pneumatic soft robots (PMSQ)."""

import os as _os

# Before NumPy starts its OpenBLAS pool (see softquad._threads for why).
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"
