"""Newton's method with a backtracking line search on an energy (incremental potential).

The objective provides value, reduced gradient and Hessian values in the assembler's fixed
pattern. Elastic Hessians are PSD-projected per integration point; the pressure stiffness is
included when the total stays positive definite and dropped (with the exact gradient kept, so
the minimiser is unchanged) when it does not.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from softquad.errors import ConvergenceError
from softquad.solvers.linear import NotPositiveDefinite


@dataclass
class NewtonOptions:
    rtol: float = 1e-8  # |g| <= rtol * force scale
    atol: float = 1e-12  # N, absolute floor
    max_iterations: int = 50
    max_line_search: int = 30
    armijo: float = 1e-4
    min_iterations: int = 0


@dataclass
class NewtonStats:
    iterations: int = 0
    residual: float = 0.0
    tolerance: float = 0.0
    assembly_s: float = 0.0
    factor_s: float = 0.0
    solve_s: float = 0.0
    line_search_evals: int = 0
    pressure_stiffness_dropped: int = 0
    history: list = field(default_factory=list)


# objective(u, order, with_pressure_hessian) -> (energy, gradient, hessian_data)
Objective = Callable[[np.ndarray, int, bool], tuple]


def minimize(
    objective: Objective,
    u0: np.ndarray,
    linear_solver,
    force_scale: float,
    options: NewtonOptions | None = None,
    context: str = "",
    diagnose: Callable[[np.ndarray], str] | None = None,
) -> tuple[np.ndarray, NewtonStats]:
    opt = options or NewtonOptions()
    st = NewtonStats()
    u = u0.copy()
    t0 = time.perf_counter()
    E, g, H = objective(u, 2, True)
    st.assembly_s += time.perf_counter() - t0
    if not np.isfinite(E):
        raise ConvergenceError(
            f"{context}: the initial guess has infinite or NaN energy (an inverted element?). "
            + (diagnose(u) if diagnose else "")
        )
    tol = max(opt.rtol * max(force_scale, np.linalg.norm(g)), opt.atol)
    st.tolerance = tol
    for it in range(opt.max_iterations + 1):
        gnorm = float(np.linalg.norm(g))
        st.history.append(gnorm)
        if not np.isfinite(gnorm):
            raise ConvergenceError(
                f"{context}: NaN in the residual at Newton iteration {it}. "
                + (diagnose(u) if diagnose else "")
            )
        if gnorm <= tol and it >= opt.min_iterations:
            st.iterations, st.residual = it, gnorm
            return u, st
        if it == opt.max_iterations:
            break
        d, slope = _newton_direction(objective, u, g, H, linear_solver, st)
        if d is None:
            raise ConvergenceError(
                f"{context}: the projected Hessian is not positive definite at Newton "
                f"iteration {it}: a rigid-body mode is not constrained (fix more nodes) or "
                "an element collapsed. " + (diagnose(u) if diagnose else "")
            )
        alpha = 1.0
        t3 = time.perf_counter()
        for _ in range(opt.max_line_search):
            E_new = objective(u + alpha * d, 0, False)[0]
            st.line_search_evals += 1
            if np.isfinite(E_new) and E_new <= E + opt.armijo * alpha * slope:
                break
            alpha *= 0.5
        else:
            # No decrease found; accept when already at the round-off level of the energy.
            if gnorm <= 1e3 * tol:
                st.iterations, st.residual = it, gnorm
                st.assembly_s += time.perf_counter() - t3
                return u, st
            raise ConvergenceError(
                f"{context}: the line search found no energy decrease at Newton iteration {it} "
                f"(|g| = {gnorm:.3e} N, tolerance {tol:.3e} N). Try a smaller time step, more "
                "load steps, or a finer mesh. " + (diagnose(u) if diagnose else "")
            )
        u = u + alpha * d
        E, g, H = objective(u, 2, True)
        st.assembly_s += time.perf_counter() - t3
    raise ConvergenceError(
        f"{context}: Newton did not converge in {opt.max_iterations} iterations "
        f"(|g| = {st.history[-1]:.3e} N, tolerance {tol:.3e} N; history "
        f"{[f'{h:.2e}' for h in st.history[-5:]]}). Try a smaller time step or more load "
        "steps. " + (diagnose(u) if diagnose else "")
    )


def _newton_direction(objective, u, g, H, linear_solver, st: NewtonStats):
    """Solve H d = -g; if H (with pressure stiffness) is not positive definite or d is not a
    descent direction, retry with the pressure stiffness dropped. None if that fails too."""
    for attempt in range(2):
        t1 = time.perf_counter()
        try:
            linear_solver.factor(H)
        except NotPositiveDefinite:
            d = None
        else:
            t2 = time.perf_counter()
            st.factor_s += t2 - t1
            d = -linear_solver.solve(g)
            st.solve_s += time.perf_counter() - t2
            slope = float(g @ d)
            if np.all(np.isfinite(d)) and slope < 0:
                return d, slope
        if attempt == 0:
            st.pressure_stiffness_dropped += 1
            t3 = time.perf_counter()
            _, _, H = objective(u, 2, False)
            st.assembly_s += time.perf_counter() - t3
    return None, 0.0
