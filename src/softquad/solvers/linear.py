"""Sparse direct solvers for the reduced Newton systems, with the symbolic analysis reused.

The sparsity pattern of a model's system never changes, so the fill-reducing ordering and
symbolic factorisation are computed once and each Newton iteration does only the numeric
factorisation (design.md: MKL PARDISO in SPD mode 40-60 ms for one paper arm, SciPy splu
about 0.55 s). Backends:
  "pardiso": MKL PARDISO (the mkl_rt that pypardiso locates; x86_64 pip wheels), real SPD
             (mtype 2, Cholesky), called directly through ctypes on the upper triangle with
             0-based indices prepared once (no per-call index conversion);
  "scipy":   SciPy's SuperLU with the symmetric-mode options (pure-SciPy fallback).

Reproducibility: before MKL's first computation, PARDISO runs in MKL's conditional numerical
reproducibility mode (mkl_cbwr_set) with dynamic threading off, so the same system gives the
same bits from run to run (issue 9 item 8: without it, 6 distinct results in 9 runs). The
default branch is AVX2, a fixed code path that also gives the same bits on every Intel AVX2
machine. Where MKL refuses it (a CPU without AVX2, or a non-Intel one: MKL's CNR branches other
than AUTO and COMPATIBLE are Intel-only), AUTO is used: MKL's best branch for this CPU, fixed for
the process, which keeps the guarantee (the same bits on the same machine, docs/reliability.md).
COMPATIBLE (SSE2) would also fix the bits across machines, but costs 2.2x per factorisation: on
the AMD EPYC test machine (2026-12-16) a paper-arm factorisation took 560 ms against 260 ms with
AUTO (benchmarks/bench_factor.py --threads 1 --iparm 24=0, with and without --cbwr
COMPATIBLE). SOFTQUAD_MKL_CBWR=OFF | AUTO | COMPATIBLE | AVX2 | AVX512 picks another
branch; it is read when the first PARDISO solver is created. No environment variable is set.
"""

from __future__ import annotations

import contextlib
import ctypes
import os

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from softquad.errors import SoftquadError

#: Precisions of the factorisation: "double" (float64), or "single" (a float32 factor of the
#: float64 matrix, solves in float32: an approximate inverse, for chord steps; module docstring).
PRECISIONS = ("double", "single")


def check_precision(precision: str) -> None:
    if precision not in PRECISIONS:
        raise SoftquadError(f"factor precision must be one of {PRECISIONS}, got {precision!r}")


class NotPositiveDefinite(SoftquadError, ArithmeticError):
    """The matrix handed to an SPD factorisation is not positive definite."""


def pardiso_available() -> bool:
    try:
        import pypardiso  # noqa: F401
    except Exception:
        return False
    return True


def default_backend() -> str:
    env = os.environ.get("SOFTQUAD_LINEAR_SOLVER")
    if env:
        return env
    return "pardiso" if pardiso_available() else "scipy"


# ------------------------------------------------------------------------------------- MKL
#: MKL CNR branches (mkl_cbwr.h).
CBWR_BRANCHES = {"OFF": 0, "AUTO": 2, "COMPATIBLE": 3, "AVX2": 10, "AVX512": 12}
_MKL_CBWR_ALL = ~0
#: The default branch (module docstring).
DEFAULT_CBWR = "AVX2"
_mkl_state: dict = {}


def mkl_library() -> ctypes.CDLL:
    """The mkl_rt shared library that pypardiso loads (one handle per process)."""
    if "lib" not in _mkl_state:
        import pypardiso

        # The solver pypardiso makes at import (pypardiso.ps): a new PyPardisoSolver would
        # search sys.prefix for mkl_rt again (glob, 0.5 s per process here).
        made = getattr(pypardiso, "ps", None)
        lib = getattr(made, "libmkl", None)
        _mkl_state["lib"] = lib if lib is not None else pypardiso.PyPardisoSolver().libmkl
    return _mkl_state["lib"]


def configure_mkl_reproducibility(branch: str | None = None) -> dict:
    """Put MKL in CNR mode (once per process, before its first computation).

    Returns {"requested", "active", "reproducible"}; "active" is MKL's branch afterwards. If
    MKL already computed something in this process the mode cannot change any more: then the
    active branch is reported, and reproducible is False unless CNR was already on.
    """
    if "cbwr" in _mkl_state:
        return _mkl_state["cbwr"]
    name = (branch or os.environ.get("SOFTQUAD_MKL_CBWR") or DEFAULT_CBWR).upper()
    if name not in CBWR_BRANCHES:
        raise SoftquadError(f"SOFTQUAD_MKL_CBWR={name!r} is not one of {sorted(CBWR_BRANCHES)}")
    lib = mkl_library()
    lib.MKL_Set_Dynamic(ctypes.c_int(0))  # a fixed thread count: a condition of CNR
    status = 0
    if CBWR_BRANCHES[name]:
        status = int(lib.MKL_CBWR_Set(ctypes.c_int(CBWR_BRANCHES[name])))  # 0: success
        if status != 0 and name == DEFAULT_CBWR:  # not served on this CPU: its own fixed branch
            name = "AUTO"
            status = int(lib.MKL_CBWR_Set(ctypes.c_int(CBWR_BRANCHES[name])))
    active = int(lib.MKL_CBWR_Get(ctypes.c_int(_MKL_CBWR_ALL)))
    _mkl_state["cbwr"] = {
        "requested": name,
        "status": status,
        "active": active,
        "reproducible": active not in (0, 1),
    }
    return _mkl_state["cbwr"]


_PARDISO_ARGTYPES: list = [
    ctypes.c_void_p,  # pt (64 handles)
    ctypes.POINTER(ctypes.c_int32),  # maxfct
    ctypes.POINTER(ctypes.c_int32),  # mnum
    ctypes.POINTER(ctypes.c_int32),  # mtype
    ctypes.POINTER(ctypes.c_int32),  # phase
    ctypes.POINTER(ctypes.c_int32),  # n
    ctypes.c_void_p,  # a
    ctypes.c_void_p,  # ia
    ctypes.c_void_p,  # ja
    ctypes.c_void_p,  # perm
    ctypes.POINTER(ctypes.c_int32),  # nrhs
    ctypes.c_void_p,  # iparm
    ctypes.POINTER(ctypes.c_int32),  # msglvl
    ctypes.c_void_p,  # b
    ctypes.c_void_p,  # x
    ctypes.POINTER(ctypes.c_int32),  # error
]


class PardisoSPD:
    """MKL PARDISO, real symmetric positive definite (mtype 2), upper-triangle CSR input.

    iparm (1-based as in the MKL manual): 1 = 1 our values; 2 = 2 METIS nested dissection;
    4 = 0 no CG; 8 = 0 no iterative refinement beyond what pivot perturbation needs (none in
    SPD mode: a non-positive pivot is error -4); 11 = 0 and 13 = 0 no scaling or matching
    (only used for unsymmetric / indefinite types); 18 = -1 and 19 = -1 report nnz(L) and
    the factorisation's Mflop; 35 = 1 zero-based indices; 24 = 1: the two-level
    factorisation, whose solve phase is also faster (and runs in parallel where MKL has threads).
    On the AMD EPYC machine (2026-12-16, benchmarks/bench_factor.py against --iparm 24=0) it took
    the paper arm's factorisation (2 threads) from 136 to 112-122 ms and its solve from 12.5 to
    4.2 ms (coarse tet10: 242 -> 228 ms, 13.0 -> 5.9 ms), and on one thread the coarse tet4
    arm's (3.3k unknowns) from 15.0-15.8 to 13.2-13.3 ms and 1.06-1.18 to 0.65-0.76 ms; it is
    faster on 3D Laplacians from 64 to 8000 unknowns too, and deterministic run to run under
    CNR. (24 = 10, the "improved" two-level variant, crashed MKL 2026.2 on the coarse tet10
    matrix.) PARDISO does not report the Mflop in the two-level mode (factor_mflop = -1).
    precision "single": 28 = 1, the values, right-hand sides and solutions in float32 (the
    matrix is rounded on the way in, the solution widened on the way out); an approximate
    inverse for chord steps, checked by solvers.mixed_precision, which is what
    make_linear_solver(..., "single") returns.
    """

    name = "pardiso"

    def __init__(
        self, indptr: np.ndarray, indices: np.ndarray, upper: np.ndarray, n: int, precision: str = "double"
    ):
        from softquad._threads import configure_threads

        check_precision(precision)
        self.precision = precision
        self._dtype = np.float32 if precision == "single" else np.float64

        self.reproducibility = configure_mkl_reproducibility()
        configure_threads(n)  # MKL is loaded now, so its pool can be limited as well
        self._lib = mkl_library()
        self._pardiso = self._lib.pardiso
        self._pardiso.argtypes = _PARDISO_ARGTYPES
        self._pardiso.restype = None
        rows = np.repeat(np.arange(n), np.diff(indptr))
        self._upper = np.ascontiguousarray(upper, dtype=np.int64)
        if np.any(indices[self._upper] < rows[self._upper]):  # pragma: no cover - caller bug
            raise SoftquadError("PardisoSPD: 'upper' must select the entries with column >= row")
        self._ja = np.ascontiguousarray(indices[self._upper], dtype=np.int32)
        self._ia = np.searchsorted(rows[self._upper], np.arange(n + 1)).astype(np.int32)
        self._a = np.zeros(len(self._ja), dtype=self._dtype)
        self._n = n
        self._pt = np.zeros(64, dtype=np.int64)
        self._iparm = np.zeros(64, dtype=np.int32)
        for k, v in {1: 1, 2: 2, 4: 0, 8: 0, 10: 8, 11: 0, 13: 0, 18: -1, 19: -1, 35: 1}.items():
            self._iparm[k - 1] = v
        self._iparm[24 - 1] = 1  # two-level factorisation (class docstring)
        self._iparm[28 - 1] = int(precision == "single")  # float32 factor, values and solves
        self._perm = np.zeros(max(n, 1), dtype=np.int32)
        self._analysed = False
        self._factored = False
        self.generation = 0  # factorisations started so far (who holds a factor checks it)

    # ------------------------------------------------------------------ PARDISO call
    def _call(
        self, phase: int, b: np.ndarray | None = None, x: np.ndarray | None = None, nrhs: int = 1
    ) -> None:
        err = ctypes.c_int32(0)
        one = ctypes.c_int32(1)
        dummy = np.zeros(1, dtype=self._dtype)
        self._pardiso(
            self._pt.ctypes.data,
            ctypes.byref(one),
            ctypes.byref(one),
            ctypes.byref(ctypes.c_int32(2)),
            ctypes.byref(ctypes.c_int32(phase)),
            ctypes.byref(ctypes.c_int32(self._n)),
            self._a.ctypes.data,
            self._ia.ctypes.data,
            self._ja.ctypes.data,
            self._perm.ctypes.data,
            ctypes.byref(ctypes.c_int32(nrhs)),
            self._iparm.ctypes.data,
            ctypes.byref(ctypes.c_int32(0)),
            (dummy if b is None else b).ctypes.data,
            (dummy if x is None else x).ctypes.data,
            ctypes.byref(err),
        )
        if err.value == -4:
            raise NotPositiveDefinite(
                f"PARDISO (SPD mode): zero or negative pivot (error -4); the matrix of {self._n} "
                "unknowns is not positive definite"
            )
        if err.value != 0:
            raise SoftquadError(f"PARDISO phase {phase} failed with error {err.value} (see the MKL manual)")

    def factor(self, data: np.ndarray) -> None:
        """Numeric Cholesky factorisation of the matrix with these CSR values (full pattern);
        the ordering and symbolic analysis are done on the first call only."""
        if self.precision == "single":
            self._a[:] = data[self._upper]
        else:
            np.take(data, self._upper, out=self._a)
        self._factored = False
        self.generation += 1
        if not self._analysed:
            self._call(11)
            self._analysed = True
        self._call(22)
        self._factored = True

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        if not self._factored:
            raise SoftquadError("PardisoSPD.solve before a successful factor()")
        b = np.asfortranarray(rhs, dtype=self._dtype).reshape(self._n, -1, order="F")
        x = np.zeros_like(b, order="F")
        self._call(33, b, x, nrhs=b.shape[1])
        return np.ascontiguousarray(x, dtype=np.float64).reshape(rhs.shape)

    @property
    def factor_nnz(self) -> int:
        """Non-zeros of the Cholesky factor (after the analysis)."""
        return int(self._iparm[17])

    @property
    def factor_mflop(self) -> int:
        """Mflop of one numeric factorisation (after the analysis)."""
        return int(self._iparm[18])

    def release(self) -> None:
        """Free PARDISO's internal memory (phase -1); the solver is unusable afterwards."""
        if self._analysed:
            self._call(-1)
            self._analysed = self._factored = False

    def __del__(self):  # pragma: no cover - interpreter shutdown order varies
        with contextlib.suppress(Exception):
            self.release()


class ScipyLU:
    """SciPy SuperLU in symmetric mode (no symbolic reuse; the pure-SciPy fallback)."""

    name = "scipy"

    def __init__(
        self, indptr: np.ndarray, indices: np.ndarray, upper: np.ndarray, n: int, precision: str = "double"
    ):
        from softquad._threads import configure_threads

        check_precision(precision)
        self.precision = precision
        self._dtype = np.float32 if precision == "single" else np.float64
        configure_threads(n)
        self._indptr, self._indices, self._n = indptr, indices, n
        self._lu: spla.SuperLU | None = None
        self.generation = 0  # factorisations started so far (who holds a factor checks it)

    def factor(self, data: np.ndarray) -> None:
        self.generation += 1
        A = sp.csc_matrix(
            (data.astype(self._dtype, copy=False), self._indices, self._indptr), shape=(self._n, self._n)
        )
        # A is symmetric, so its CSR arrays read as CSC describe the same matrix.
        try:
            self._lu = spla.splu(
                A,
                permc_spec="MMD_AT_PLUS_A",
                diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )
        except RuntimeError as exc:  # exactly singular
            raise NotPositiveDefinite(str(exc)) from exc

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        if self._lu is None:
            raise RuntimeError("ScipyLU.solve called before factor")
        return self._lu.solve(rhs.astype(self._dtype, copy=False)).astype(np.float64, copy=False)


def make_linear_solver(assembler, backend: str | None = None, precision: str = "double"):
    backend = backend or default_backend()
    if backend == "pardiso":
        if not pardiso_available():
            raise SoftquadError(
                "linear solver 'pardiso' needs pypardiso (pip install pypardiso, x86_64 only); "
                "use backend 'scipy' instead"
            )
        cls: type[PardisoSPD] | type[ScipyLU] = PardisoSPD
    elif backend == "scipy":
        cls = ScipyLU
    else:
        raise SoftquadError(f"unknown linear solver {backend!r}; use 'pardiso' or 'scipy'")
    check_precision(precision)
    a = assembler
    if precision == "single":  # a float32 factor, checked, float64 where it does not serve
        from softquad.solvers.mixed_precision import CheckedSinglePrecision

        def make(p: str):
            return cls(a.indptr, a.indices, a.upper, a.n, p)

        return CheckedSinglePrecision(make, a.indptr, a.indices, a.n, cls.name)
    return cls(a.indptr, a.indices, a.upper, a.n)
