"""A sparse LU for Newton matrices that are not symmetric (non-conservative terms).

A follower load's Jacobian is not symmetric, so Newton on a problem with one needs the full
matrix: the System's pattern is structurally symmetric and its CSR data holds every entry, so
the same arrays describe the unsymmetric matrix. SciPy's SuperLU with COLAMD ordering.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from softquad.solvers.linear import NotPositiveDefinite

__all__ = ["GeneralLU"]


class GeneralLU:
    name = "scipy-lu"
    spd = False  # the Newton step need not be an energy descent direction (no energy)

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, n: int):
        self._indptr, self._indices, self._n = indptr, indices, n
        self._lu: spla.SuperLU | None = None
        self.generation = 0  # factorisations started so far (who holds a factor checks it)

    def factor(self, data: np.ndarray) -> None:
        self.generation += 1
        A = sp.csr_matrix((data, self._indices, self._indptr), shape=(self._n, self._n)).tocsc()
        try:
            self._lu = spla.splu(A, permc_spec="COLAMD")
        except RuntimeError as exc:  # exactly singular
            raise NotPositiveDefinite(str(exc)) from exc

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        if self._lu is None:
            raise RuntimeError("GeneralLU.solve before a successful factor()")
        return self._lu.solve(np.asarray(rhs, dtype=float))
