"""Secant (L-BFGS) corrections on top of a held factorisation: chord steps that learn.

A chord step d = -P^-1 g with the factor P of an earlier Newton matrix converges linearly, at
the rate of the largest |1 - lambda| over the eigenvalues lambda of P^-1 H (H the current
tangent). The few eigen-directions in which an older tangent differs most (the soft bending
modes whose stiffness follows the deformation, the cavity pressure stiffness) are exactly what
the secant pairs s = u_{k+1} - u_k, y = g_{k+1} - g_k of the iterates sample, so the limited-
memory BFGS update with P^-1 as its initial inverse Hessian (Nocedal & Wright, Numerical
Optimization, 2nd ed., Alg. 7.4, the two-loop recursion with H_k^0 = P^-1 instead of a scaled
identity) corrects them: each iteration costs one solve with P and a few vector operations, no
Hessian assembly and no factorisation. The inverse stays symmetric positive definite while
every stored pair has s . y > 0 (pairs that do not are skipped, Alg. 7.4's condition), so the
direction is a descent direction of the energy and the line search applies unchanged.

Only for the conservative (SPD) case; the pairs belong to one initial matrix P and are dropped
when P is refactored.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

__all__ = ["SecantMemory"]


class SecantMemory:
    """The last `size` secant pairs (s, y) with s . y > 0, and the two-loop product."""

    def __init__(self, size: int):
        if size < 0:
            raise ValueError(f"SecantMemory size must be >= 0, got {size}")
        self.size = size
        self._pairs: deque[tuple[np.ndarray, np.ndarray, float]] = deque(maxlen=max(size, 1))
        self.skipped = 0  # pairs not stored because s . y <= 0 (or not finite)
        # The unknowns where the factorisation these pairs correct was made (for
        # solvers.rotated_factor); None when unknown.
        self.anchor: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self._pairs) if self.size else 0

    def clear(self) -> None:
        self._pairs.clear()

    def push(self, s: np.ndarray, y: np.ndarray) -> bool:
        """Store the pair when its curvature s . y is positive (relative to |s| |y|, so that
        round-off pairs near convergence are not stored either). Returns whether it was."""
        if not self.size:
            return False
        sy = float(s @ y)
        scale = float(np.linalg.norm(s) * np.linalg.norm(y))
        if not (np.isfinite(sy) and sy > 1e-12 * scale and scale > 0):
            self.skipped += 1
            return False
        self._pairs.append((s.copy(), y.copy(), 1.0 / sy))
        return True

    def apply(self, g: np.ndarray, base_solve: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """H_k^-1 g by the two-loop recursion, base_solve(r) = P^-1 r the initial inverse."""
        if not len(self):
            return base_solve(g)
        q = g.copy()
        alphas = []
        for s, y, rho in reversed(self._pairs):
            a = rho * float(s @ q)
            q -= a * y
            alphas.append(a)
        r = base_solve(q)
        for (s, y, rho), a in zip(self._pairs, reversed(alphas), strict=True):
            b = rho * float(y @ r)
            r += (a - b) * s
        return r
