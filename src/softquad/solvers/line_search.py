"""The Newton solver's line search (softquad.solvers.newton.minimize), and which exceptions
count as "this iterate cannot be evaluated" rather than a bug.

Armijo backtracking on the energy, on the energy with the follower loads frozen, or on the
residual merit |g|^2 / 2 (non-conservative problems); a trial point whose evaluation raises a
numerical error is treated like one of infinite energy and backtracked from.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from softquad.solvers.linear import NotPositiveDefinite

if TYPE_CHECKING:
    from softquad.solvers.newton import NewtonOptions

__all__ = ["is_numerical", "line_search", "numerical_errors"]


def numerical_errors() -> tuple[type[BaseException], ...]:
    """Exceptions that mean "this iterate cannot be evaluated or solved", not a bug: LAPACK's
    LinAlgError (eigh/svd on inf), floating-point traps, SciPy's ValueError on NaN input, and
    PARDISO's error when pypardiso is loaded (issue 9: such an error ended a run with a
    traceback). softquad's own errors (bad input) are not among them: see is_numerical."""
    import sys

    errors: list[type[BaseException]] = [np.linalg.LinAlgError, ArithmeticError, ValueError]
    wrapper = sys.modules.get("pypardiso.pardiso_wrapper")
    if wrapper is not None and hasattr(wrapper, "PyPardisoError"):
        errors.append(wrapper.PyPardisoError)
    return tuple(errors)


def is_numerical(exc: BaseException) -> bool:
    from softquad.errors import SoftquadError

    return isinstance(exc, numerical_errors()) and not (
        isinstance(exc, SoftquadError) and not isinstance(exc, NotPositiveDefinite)
    )


#: Relative size of an energy change that is indistinguishable from round-off (1e4 ulp).
_ENERGY_ROUNDOFF = 1e4 * np.finfo(float).eps


def line_search(objective, u, d, E, g, slope, mode, opt: NewtonOptions, conservative: bool, res, frozen=None):
    """Armijo backtracking: on the energy (conservative), on the energy with the follower loads
    frozen (frozen = g_nc(u) . d, when that is a descent direction), or on phi = |g|^2 / 2.

    Returns (alpha, found, accepted): accepted = (energy, gradient) at u + alpha d when the
    accepting evaluation computed both. The full step alpha = 1, which Newton takes almost
    always, is evaluated with its gradient at once (one evaluation instead of an energy and then
    a gradient evaluation); shorter trials evaluate the energy alone."""
    alpha = 1.0
    phi0 = 0.5 * float(g @ g)
    energy = conservative or (frozen is not None and slope < 0)
    gnorm = float(np.linalg.norm(g))
    for _ in range(opt.max_line_search):
        # A trial point that cannot be evaluated (LAPACK fails on an overflowing F) is outside
        # the admissible set, like one with infinite energy: backtrack from it.
        if energy:
            full = alpha == 1.0
            E_trial, g_new = _trial(objective, u + alpha * d, 1 if full else 0, mode)
            E_new = E_trial + (0.0 if frozen is None else alpha * frozen)
            res.line_search_evals += 1
            if np.isfinite(E_new) and E_new <= E + opt.armijo * alpha * slope:
                return alpha, True, (E_trial, g_new) if full else None
            # Near the minimum the expected decrease alpha |slope| falls below the round-off of
            # the energy itself and Armijo cannot be decided: accept the step if the residual
            # falls instead (else it would backtrack ~30 times and stop on the 1e3 tol rule).
            if np.isfinite(E_new) and abs(alpha * slope) <= _ENERGY_ROUNDOFF * max(abs(E), abs(E_new)):
                if g_new is None:
                    g_new = objective(u + alpha * d, 1, mode)[1]
                    res.line_search_evals += 1
                if np.all(np.isfinite(g_new)) and float(np.linalg.norm(g_new)) < gnorm:
                    return alpha, True, None
        else:
            E_new, g_res = _trial(objective, u + alpha * d, 1, mode)
            g_new = np.full(u.shape, np.nan) if g_res is None else g_res
            res.line_search_evals += 1
            phi = 0.5 * float(g_new @ g_new) if np.all(np.isfinite(g_new)) else np.inf
            # For the exact Newton step d phi / d alpha = -2 phi at alpha = 0.
            if np.isfinite(phi) and phi <= (1.0 - 2.0 * opt.armijo * alpha) * phi0:
                return alpha, True, (E_new, g_new)
        alpha *= 0.5
    return alpha, False, None


def _trial(objective, u, order: int, mode: str) -> tuple[float, np.ndarray | None]:
    """(energy, gradient or None for order 0) of objective(u, order, mode), or (inf, a NaN
    vector) where the evaluation raises a numerical error."""
    try:
        E, g, _ = objective(u, order, mode)
    except Exception as exc:
        if not is_numerical(exc):
            raise
        return np.inf, np.full(u.shape, np.nan)
    return E, (g if order >= 1 else None)
