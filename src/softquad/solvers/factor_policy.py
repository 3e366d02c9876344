"""The parts of the Newton factor policy (solvers.newton "Fewer factorisations") that decide
and make a factorisation: the refresh rule for a held factor, and the Newton step of a fresh one.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from softquad.solvers.linear import NotPositiveDefinite

if TYPE_CHECKING:
    from softquad.solvers.newton import NewtonOptions, NewtonResult

__all__ = ["chord_is_poor", "newton_direction"]


def chord_is_poor(gnorm: float, gnew: float, opt: NewtonOptions) -> bool:
    """The refresh rule of a held factor: a chord step that took |g| from gnorm to gnew
    contracted by less than NewtonOptions.contraction, so the factor should be replaced (or
    the step taken by PCG). A cost-aware rule (refactor when log(tol / |g|) / log(rho) more
    chord steps would cost more than a factorisation) measured worse on the paper arm: it
    refactored every step, because the secant-corrected chord steps contract faster than the
    last ratio predicts."""
    return not gnew <= opt.contraction * gnorm


def newton_direction(objective, u, g, H, modes, linear_solver, res: NewtonResult):
    """Solve H d = -g with the first Newton matrix (of `modes`, H being the first's values)
    that is positive definite and gives a descent direction; the factorisation is left in
    linear_solver. (None, 0) if none does."""
    for k, m in enumerate(modes):
        if k > 0:
            res.fallbacks[m] = res.fallbacks.get(m, 0) + 1
            t3 = time.perf_counter()
            H = objective(u, 2, m)[2]
            res.assembly_s += time.perf_counter() - t3
        t1 = time.perf_counter()
        res.factorizations += 1
        try:
            linear_solver.factor(H)
        except NotPositiveDefinite:
            res.factor_s += time.perf_counter() - t1
            continue
        t2 = time.perf_counter()
        res.factor_s += t2 - t1
        d = -linear_solver.solve(g)
        res.solve_s += time.perf_counter() - t2
        slope = float(g @ d)
        if np.all(np.isfinite(d)) and (slope < 0 or not getattr(linear_solver, "spd", True)):
            return d, slope
    return None, 0.0
