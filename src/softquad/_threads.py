"""Thread pools: OpenBLAS pinned to one thread; MKL (PARDISO) and numba threads by size.

Nothing happens at import: importing softquad sets no environment variable and touches no
pool. configure_threads() applies the limits at run time through threadpoolctl; the linear
solvers call it when they are created (PardisoSPD after MKL is loaded, so that MKL's pool is
limited too), and a caller may call it earlier. It is idempotent.

Why (design.md, BENCHMARKS.md): on 2 cores, competing OpenBLAS (NumPy, SciPy) and MKL pools
made solves 2-10x slower, and NumPy/SciPy here only run small batched kernels where threads do
not pay. MKL (PARDISO) runs by system size:
  below LARGE_SYSTEM unknowns: one thread. On the coarse arm (3.3k unknowns) a step took 0.27 s
      with MKL and numba on one thread and 0.56 s with two each (the pools spin-wait against each
      other; an SPD factorisation of that size takes about 5 ms, too little to share);
  from LARGE_SYSTEM up: mkl_threads() threads (MKL_NUM_THREADS if set, else the cores, at most
      MAX_MKL_THREADS). The factorisation is then most of a step and runs while nothing else
      does: on the 2-core AMD EPYC machine (2026-12-16) two threads took a paper-arm
      factorisation (24k unknowns, 3.8 GFlop) from 260 to 145 ms and a coarse tet10 one (22k,
      7.2 GFlop) from 489 to 264 ms, with the same solution bits (benchmarks/bench_factor.py
      --threads 1 --iparm 24=0 against --iparm 24=0).
A fixed MKL thread count is also a condition of MKL's bit-for-bit reproducibility
(softquad.solvers.linear): the count is set explicitly, never left to MKL's dynamic choice.
Processes that run side by side (sweep workers, the ROM training pool) set MKL_NUM_THREADS=1
first (softquad.sweep.execute.limit_threads), so they do not oversubscribe the cores. numba runs
one thread: the fused element kernels (softquad.fem.elastic) are serial, and the older parallel
ones would compete with MKL's pool.
SOFTQUAD_KEEP_THREADS=1 leaves every pool alone.

threadpoolctl matches the keys of a limits dict against each library's file-name prefix and
its user API ("blas", "openmp"), not its internal API: {"openblas": 1} reaches neither NumPy's
nor SciPy's libscipy_openblas, and {"mkl": 1} not libmkl_rt. The keys below are prefixes.
"""

from __future__ import annotations

import os

#: From this many unknowns MKL gets mkl_threads() threads (the module docstring).
LARGE_SYSTEM = 10_000
#: The most MKL threads softquad asks for unless MKL_NUM_THREADS says otherwise (2 measured).
MAX_MKL_THREADS = 2
#: File-name prefixes (threadpoolctl) of the OpenBLAS builds NumPy / SciPy wheels ship.
OPENBLAS_PREFIXES = ("libscipy_openblas", "libopenblas")
#: File-name prefixes of MKL's runtime library (the one pypardiso loads).
MKL_PREFIXES = ("libmkl_rt", "mkl_rt")
_applied: dict = {}


def configure_threads(n_unknowns: int | None = None) -> dict:
    """Limit OpenBLAS to one thread, MKL to one below LARGE_SYSTEM unknowns, else mkl_threads().

    Returns the limits applied (empty with SOFTQUAD_KEEP_THREADS or without threadpoolctl).
    Call again after a new library is loaded (MKL by the first PARDISO solver) to cover it.
    """
    if os.environ.get("SOFTQUAD_KEEP_THREADS"):
        return {}
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dependency
        return {}
    small = n_unknowns is None or n_unknowns < LARGE_SYSTEM
    limits = dict.fromkeys(OPENBLAS_PREFIXES, 1)
    limits.update(dict.fromkeys(MKL_PREFIXES, 1 if small else mkl_threads()))
    threadpool_limits(limits=limits)  # kept for the process (not a context manager here)
    _applied.update(limits)
    try:  # one numba thread: the fused kernels are serial, and the older parallel ones
        # (fem.kernels, fem.snh_kernel) would spin against MKL's pool on 2 cores
        import numba

        numba.set_num_threads(1)
        _applied["numba"] = numba.get_num_threads()
    except ImportError:  # pragma: no cover
        pass
    return dict(_applied)


def mkl_threads() -> int:
    """MKL threads for a large system: MKL_NUM_THREADS when set (a sweep worker sets 1), else
    the cores this process may use, at most MAX_MKL_THREADS."""
    env = os.environ.get("MKL_NUM_THREADS", "").strip()
    if env.isdigit() and int(env) >= 1:
        return int(env)
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, MAX_MKL_THREADS))
