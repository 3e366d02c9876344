"""Thread pools: let MKL (PARDISO) and numba own the cores, pin OpenBLAS to one thread.

design.md: on 2 cores, competing OpenBLAS (NumPy, SciPy) and MKL pools made solves 2-10x
slower. NumPy/SciPy here only do small batched kernels, where threads do not pay.
"""

from __future__ import annotations

import os

_configured = False


def configure_threads() -> None:
    global _configured
    if _configured or os.environ.get("SOFTQUAD_KEEP_THREADS"):
        return
    _configured = True
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        return
    threadpool_limits(limits={"openblas": 1})
