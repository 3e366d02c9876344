"""A float32 factorisation of the float64 Newton matrix, checked, with float64 where it does
not serve (NewtonOptions.factor_precision = "single", issue 11).

Newton's gradient is float64 and its convergence test is unchanged, so the factor only has to
be a good chord matrix, not an exact inverse: a chord step with a float32 factor of the
current tangent divides |g| by about 1/r, r the relative residual of one float32 solve, as long
as r is well below the policy's contraction. In float32 MKL PARDISO factors in half the time and
solves in 0.6x (AMD EPYC, 2026-12-17, ad hoc, the paper arm's implicit Euler matrix: 135 -> 67
ms and 4.9 -> 3.0 ms; the coarse tet10 arm's: 226 -> 116 ms), and its factor takes half the
memory. The relative residuals r of one float32 solve measured there:

  matrix                            implicit Euler (dt = 10 ms)   static (no inertia)
  paper tet4 arm                    2.7e-3                        7.3e-3
  coarse tet4 arm                   5.1e-3                        1.2e-2
  coarse tet10 arm                  1.7e-2                        5.1e-2

Each factorisation is checked by one solve, r = |A x - b| / |b| with b = A v for a fixed v
(two mat-vecs and a solve, about 7 ms on the paper arm). Where r exceeds MAX_RESIDUAL (the
static tet10 matrix above: its chord steps contracted by only 0.3-0.4) or the float32
factorisation finds a non-positive pivot, the same matrix is factored in float64 instead;
after MAX_FAILURES such fallbacks in a row every later factorisation is float64 too.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from softquad.errors import SoftquadError
from softquad.solvers.linear import NotPositiveDefinite

__all__ = ["MAX_FAILURES", "MAX_RESIDUAL", "CheckedSinglePrecision"]

#: The largest relative residual of one float32 solve that is kept (module docstring).
MAX_RESIDUAL = 0.03
#: Fallbacks in a row after which the float32 factorisation is no longer tried.
MAX_FAILURES = 3


class CheckedSinglePrecision:
    """An SPD solver (factor / solve / generation) over a float32 solver and, when needed, a
    float64 one of the same pattern; make(precision) builds either."""

    spd = True

    def __init__(
        self, make: Callable[[str], object], indptr: np.ndarray, indices: np.ndarray, n: int, name: str
    ):
        self._make = make
        self._single = make("single")
        self._double: object | None = None
        self._active: object | None = None
        self._indptr, self._indices, self._n = indptr, indices, n
        self.name = f"{name}-single"
        self.precision = "single"
        self.generation = 0  # factorisations started so far (who holds a factor checks it)
        self.failures = 0  # float32 factorisations in a row that did not serve
        self.fallbacks = 0  # float64 factorisations made instead, in all
        self.last_residual = float("nan")  # r of the last float32 factorisation's check
        # The fixed probe v of the check: deterministic, so runs repeat bit for bit.
        self._probe = np.random.default_rng(20261217).standard_normal(n)

    @property
    def active_precision(self) -> str | None:
        """The precision of the factorisation held now (None before the first)."""
        if self._active is None:
            return None
        return "single" if self._active is self._single else "double"

    def factor(self, data: np.ndarray) -> None:
        self.generation += 1
        self._active = None
        if self.failures < MAX_FAILURES:
            try:
                self._single.factor(data)  # type: ignore[attr-defined]
                self.last_residual = self._residual(data)
            except NotPositiveDefinite:
                self.last_residual = float("inf")
            if self.last_residual <= MAX_RESIDUAL:
                self.failures = 0
                self._active = self._single
                return
            self.failures += 1
        if self._double is None:
            self._double = self._make("double")
        self.fallbacks += 1
        self._double.factor(data)  # type: ignore[attr-defined]
        self._active = self._double

    def reset_fallbacks(self) -> None:
        """Try float32 again from the next factorisation on, as a new solver would (a restart
        point: FemPlant.restart_point)."""
        self.failures = 0

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        if self._active is None:
            raise SoftquadError("CheckedSinglePrecision.solve before a successful factor()")
        return self._active.solve(rhs)  # type: ignore[attr-defined]

    def _residual(self, data: np.ndarray) -> float:
        A = sp.csr_matrix((data, self._indices, self._indptr), shape=(self._n, self._n))
        b = A @ self._probe
        x = self._single.solve(b)  # type: ignore[attr-defined]
        r = float(np.linalg.norm(A @ x - b)) / max(float(np.linalg.norm(b)), np.finfo(float).tiny)
        return r if np.isfinite(r) else float("inf")

    @property
    def factor_nnz(self) -> int:
        return int(getattr(self._active or self._single, "factor_nnz", -1))

    def release(self) -> None:
        for s in (self._single, self._double):
            if s is not None and hasattr(s, "release"):
                s.release()
