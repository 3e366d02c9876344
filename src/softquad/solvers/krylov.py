"""Preconditioned conjugate gradients with an earlier factorisation as the preconditioner.

Inside an implicit step the Newton matrix changes little from one iterate to the next, while
factoring it is the most expensive part of an iteration (paper arm, one core: 310 ms per
PARDISO factorisation against 22 ms per solve and 2 ms per CSR mat-vec). When the factor of an
earlier iterate contracts poorly as a chord matrix, the Newton step of the CURRENT tangent H is
computed by PCG on H d = -g with that factor as the preconditioner P (Saad, Iterative Methods
for Sparse Linear Systems, 2nd ed., Alg. 9.1): each PCG iteration costs one solve with P and one
mat-vec with H. With P = H(u_old) the preconditioned operator P^-1 H is close to the identity,
so a few iterations reach a small relative residual; when they do not, the caller factors H.

Only for symmetric positive definite H and P (the conservative case). A non-positive curvature
p^T H p <= 0 means H is not positive definite: the caller then takes the direct path, which
falls back to the projected tangent (solvers.newton).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

__all__ = ["PCGResult", "krylov_direction", "preconditioned_cg"]


@dataclass
class PCGResult:
    x: np.ndarray | None  # None unless converged
    iterations: int
    residual: float  # |b - A x| of the recursion at exit
    converged: bool
    indefinite: bool = False  # met p^T A p <= 0: A is not positive definite


def preconditioned_cg(
    matvec: Callable[[np.ndarray], np.ndarray],
    precondition: Callable[[np.ndarray], np.ndarray],
    b: np.ndarray,
    tol: float,
    maxiter: int,
) -> PCGResult:
    """Solve A x = b from x = 0 until |b - A x| <= tol (Euclidean norm of the recursive
    residual), at most maxiter iterations. A and the preconditioner M ~ A^-1 must be SPD.
    Deterministic: plain NumPy reductions in a fixed order."""
    x = np.zeros_like(b)
    r = b.copy()
    rnorm = float(np.linalg.norm(r))
    if rnorm <= tol:
        return PCGResult(x, 0, rnorm, True)
    z = precondition(r)
    p = z.copy()
    rz = float(r @ z)
    for k in range(1, maxiter + 1):
        Ap = matvec(p)
        pAp = float(p @ Ap)
        if not (np.isfinite(pAp) and pAp > 0.0 and np.isfinite(rz) and rz > 0.0):
            return PCGResult(None, k, rnorm, False, indefinite=True)
        a = rz / pAp
        x += a * p
        r -= a * Ap
        rnorm = float(np.linalg.norm(r))
        if rnorm <= tol:
            return PCGResult(x, k, rnorm, True)
        z = precondition(r)
        rz_new = float(r @ z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    return PCGResult(None, maxiter, rnorm, False)


def krylov_direction(
    A, g: np.ndarray, factor, tol: float, maxiter: int
) -> tuple[np.ndarray | None, float, int]:
    """The Newton step d of H d = -g (A: H as a sparse matrix) by PCG preconditioned with the
    factorisation `factor` holds (its solve), to |H d + g| <= tol. Returns (d, g . d, PCG
    iterations); d is None when PCG does not reach tol within maxiter iterations, meets
    non-positive curvature, or gives no descent direction: the caller then factors H."""
    out = preconditioned_cg(A.dot, factor.solve, -g, tol, maxiter)
    if not out.converged or out.x is None or not np.all(np.isfinite(out.x)):
        return None, 0.0, out.iterations
    slope = float(g @ out.x)
    if not slope < 0:
        return None, 0.0, out.iterations
    return out.x, slope, out.iterations
