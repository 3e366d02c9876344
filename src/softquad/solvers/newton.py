"""Newton's method with a backtracking line search on an energy (incremental potential).

The objective provides value, reduced gradient and Hessian values in the assembler's fixed
pattern. The Newton matrix is chosen per iteration, in this order, until one is positive
definite and gives a descent direction (the gradient is always exact, so the minimiser does not
depend on the choice):
  "exact":      exact elastic tangent + exact pressure stiffness (quadratic convergence);
  "projected":  elastic tangent PSD-projected per integration point (Smith et al. 2018 sec. 4.6)
                + pressure stiffness;
  "projected_no_pressure": projected elastic tangent alone (always PSD with enough supports).
Projection alone converges only linearly for Stable Neo-Hookean with lambda = 0, whose twist
eigenvalues vanish at rest, so it is the fallback, not the default.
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
    rtol: float = 1e-7  # converged when |g| <= rtol * force scale ...
    atol: float = 1e-12  # N, absolute floor
    xtol: float = 1e-12  # ... or when the Newton step is below xtol * length scale (round-off)
    max_iterations: int = 50
    max_line_search: int = 30
    armijo: float = 1e-4
    min_iterations: int = 0
    hessian: str = "exact"  # first Newton matrix tried; see HESSIAN_MODES


@dataclass
class NewtonStats:
    iterations: int = 0
    residual: float = 0.0
    tolerance: float = 0.0
    assembly_s: float = 0.0
    factor_s: float = 0.0
    solve_s: float = 0.0
    line_search_evals: int = 0
    fallbacks: dict = field(default_factory=dict)  # Hessian mode -> times it was needed
    history: list = field(default_factory=list)


HESSIAN_MODES = ("exact", "projected", "projected_no_pressure")

# objective(u, order, hessian_mode) -> (energy, gradient, hessian_data)
Objective = Callable[[np.ndarray, int, str], tuple]


def minimize(
    objective: Objective,
    u0: np.ndarray,
    linear_solver,
    force_scale: float,
    options: NewtonOptions | None = None,
    context: str = "",
    diagnose: Callable[[np.ndarray], str] | None = None,
    length_scale: float = 1.0,
) -> tuple[np.ndarray, NewtonStats]:
    opt = options or NewtonOptions()
    st = NewtonStats()
    first_mode = opt.hessian
    if first_mode not in HESSIAN_MODES:
        raise ValueError(f"NewtonOptions.hessian must be one of {HESSIAN_MODES}, got {first_mode!r}")
    u = u0.copy()
    t0 = time.perf_counter()
    # The Hessian is assembled only once the gradient shows it is needed: the last
    # evaluation of a converged step is gradient-only (saves one of ~3 assemblies per step).
    E, g, _ = objective(u, 1, first_mode)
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
        t1 = time.perf_counter()
        H = objective(u, 2, first_mode)[2]
        st.assembly_s += time.perf_counter() - t1
        d, slope = _newton_direction(objective, u, g, H, first_mode, linear_solver, st)
        if d is None:
            raise ConvergenceError(
                f"{context}: the projected Hessian is not positive definite at Newton "
                f"iteration {it}: a rigid-body mode is not constrained (fix more nodes) or "
                "an element collapsed. " + (diagnose(u) if diagnose else "")
            )
        alpha = 1.0
        t3 = time.perf_counter()
        for _ in range(opt.max_line_search):
            E_new = objective(u + alpha * d, 0, first_mode)[0]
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
        E, g, _ = objective(u, 1, first_mode)
        st.assembly_s += time.perf_counter() - t3
        if alpha * float(np.abs(d).max(initial=0.0)) <= opt.xtol * length_scale:
            # The update is at the round-off level of the coordinates: the residual cannot
            # be reduced further in floating point.
            st.iterations, st.residual = it + 1, float(np.linalg.norm(g))
            st.history.append(st.residual)
            return u, st
    raise ConvergenceError(
        f"{context}: Newton did not converge in {opt.max_iterations} iterations "
        f"(|g| = {st.history[-1]:.3e} N, tolerance {tol:.3e} N; history "
        f"{[f'{h:.2e}' for h in st.history[-5:]]}). Try a smaller time step or more load "
        "steps. " + (diagnose(u) if diagnose else "")
    )


def _newton_direction(objective, u, g, H, mode, linear_solver, st: NewtonStats):
    """Solve H d = -g with the first Newton matrix (from `mode` on) that is positive definite
    and gives a descent direction. (None, 0) if none does."""
    modes = HESSIAN_MODES[HESSIAN_MODES.index(mode) :]
    for k, m in enumerate(modes):
        if k > 0:
            st.fallbacks[m] = st.fallbacks.get(m, 0) + 1
            t3 = time.perf_counter()
            H = objective(u, 2, m)[2]
            st.assembly_s += time.perf_counter() - t3
        t1 = time.perf_counter()
        try:
            linear_solver.factor(H)
        except NotPositiveDefinite:
            st.factor_s += time.perf_counter() - t1
            continue
        t2 = time.perf_counter()
        st.factor_s += t2 - t1
        d = -linear_solver.solve(g)
        st.solve_s += time.perf_counter() - t2
        slope = float(g @ d)
        if np.all(np.isfinite(d)) and slope < 0:
            return d, slope
    return None, 0.0
