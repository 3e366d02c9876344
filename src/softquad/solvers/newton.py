"""Newton's method with a backtracking line search, returning an exit status (never raising).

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

Globalisation: when every term is conservative, an Armijo backtracking line search on the
energy. With a non-conservative term (a follower thrust) there is no energy and the Newton
matrix is the full unsymmetric Jacobian (factored by a general LU). The line search then uses
the energy of the conservative terms plus the work of the non-conservative forces frozen at the
current iterate, Psi(u + a d) = E(u + a d) + a g_nc(u) . d, whose slope at a = 0 is the full
residual's g . d: the exact energy line search of the problem with the follower loads frozen
(SOFA's treatment of a follower load), consistent as the iterates converge. Where the Newton
step is not a descent direction of Psi (a large skew part), it falls back to the residual merit
phi = |g|^2 / 2, for which the Newton step always is (d phi / d alpha = -2 phi). The residual
merit alone stalls on bending problems: a linearised rotation stretches the elements, so |g|
grows a hundredfold along a Newton step whose energy barely changes.

Fewer factorisations (issue 11). A factorisation costs as much as the rest of an iteration
together (paper arm, one core: 310 ms, against 22 ms per solve and 55 / 143 ms per gradient /
Hessian evaluation), so each iteration picks the cheapest step that still contracts:
  chord:  d = -P^-1 g with the held factorisation P (no Hessian assembled), while each chord
          step divides |g| by at least 1/contraction;
  PCG:    once a chord step contracts less, the Newton step of the current tangent H by
          conjugate gradients preconditioned with P (solvers.krylov; SPD case only), to
          |H d + g| <= max(krylov_rtol |g|, tol / 10), a Newton step in all but round-off;
  factor: H itself is factored (and becomes the held P) when PCG needs more than
          krylov_maxiter iterations, meets non-positive curvature, or is unavailable.
Every policy keeps the convergence test, so the converged states agree to the tolerance. In
NewtonOptions() the held factor lives for one solve: the first iteration of a time step
factors, so a step is a function of its inputs only. reuse_across_solves also keeps it from
step to step (results then depend on the history at the tolerance level; ImplicitEuler()'s
default, HOLD_ACROSS_STEPS): the caller vouches for the held factor with held= (ImplicitEuler does, only
when a step continues its own last one; integrators.implicit_euler). With secant_pairs > 0 the
chord steps are corrected by L-BFGS pairs of the iterates (solvers.quasi_newton), which turns
the linear convergence of a stale factor into a faster one (solvers.factor_policy has the
refresh rule). With rotate_factor the chord matrix is the held factor carried along the body's
per-node rotations since it was made (solvers.rotated_factor), and with factor_precision
"single" it is a float32 factorisation (solvers.mixed_precision); both change only the chord
steps, never the gradient or the test. HOLD_ACROSS_STEPS is the measured combination. With the
follower load's
unsymmetric Jacobian there is no PCG and no secant correction: chord steps and refactorisation.
The trial point of the full step alpha = 1 is evaluated with its gradient at once, so an
accepted full step costs one evaluation (the same values as an energy and then a gradient
evaluation, bit for bit).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from softquad.solvers.factor_policy import chord_is_poor, newton_direction
from softquad.solvers.krylov import krylov_direction
from softquad.solvers.line_search import is_numerical, line_search
from softquad.solvers.quasi_newton import SecantMemory
from softquad.solvers.rotated_factor import rotated_solve
from softquad.solvers.status import ExitStatus

__all__ = ["HESSIAN_MODES", "HOLD_ACROSS_STEPS", "NewtonOptions", "NewtonResult", "minimize"]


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
    # The factor policy (module docstring "Fewer factorisations"). The convergence test is
    # the same for every policy, so converged states agree to the tolerance.
    reuse_factor: bool = True  # chord iterations with the held factor while |g| contracts well
    contraction: float = 0.25  # ... i.e. while an iteration divides |g| by at least 1/contraction
    krylov: bool = True  # else PCG on the current tangent, preconditioned by the held factor
    krylov_rtol: float = 1e-4  # PCG stops at |H d + g| <= max(krylov_rtol |g|, tol / 10)
    krylov_maxiter: int = 8  # ... or factors H when PCG needs more iterations than this
    # Start from the factor an earlier solve with the same factor_key left (across time
    # steps). Off in NewtonOptions() (ImplicitEuler() turns it on: HOLD_ACROSS_STEPS): a step
    # then depends on the previous step's factor, so a run restarted from a saved state agrees
    # with an uninterrupted one to the tolerance only, unless the held factor is forgotten at
    # each checkpoint (FemPlant.restart_point, which softquad.simulate calls).
    reuse_across_solves: bool = False
    # Secant (L-BFGS) pairs that correct the chord steps of the held factor (solvers.
    # quasi_newton; SPD case only); 0 = plain chord steps.
    secant_pairs: int = 0
    # The precision of the factorisation (solvers.linear.PRECISIONS; SPD solvers only):
    # "single" factors the float64 matrix in float32, half the time, as a chord matrix whose
    # solves are accurate to about 1e-3 relative; the gradient stays float64, so the
    # convergence test is unchanged and the converged states agree to the tolerance.
    factor_precision: str = "double"
    # Carry the held factor along the body's per-node rotations (solvers.rotated_factor).
    rotate_factor: bool = False


#: The factor held across time steps (measured with bench_step.py, policy "hold"; BENCHMARKS.md,
#: session 8): secant-corrected chord steps with the float32 factor carried along the node
#: rotations, a refactorisation when one contracts |g| by less than 0.7, no PCG. The default
#: of ImplicitEuler() (newton=None), with its "acceleration" predictor. On the paper arm, 20
#: steps: 196 ms per step without the rotation and in float64 (contraction 0.5), 113 with
#: both, 95 with the compact mass.
HOLD_ACROSS_STEPS: dict[str, Any] = {
    "reuse_across_solves": True,
    "secant_pairs": 8,
    "krylov": False,
    "contraction": 0.7,
    "factor_precision": "single",
    "rotate_factor": True,
}


@dataclass
class NewtonResult:
    u: np.ndarray
    status: ExitStatus = ExitStatus.CONVERGED
    iterations: int = 0
    residual: float = 0.0
    tolerance: float = 0.0
    assembly_s: float = 0.0
    factor_s: float = 0.0
    solve_s: float = 0.0
    line_search_evals: int = 0
    factorizations: int = 0
    reused: int = 0  # chord iterations: a solve with an earlier factorisation, no Hessian
    krylov_steps: int = 0  # Newton steps solved by PCG with an earlier factorisation
    krylov_iterations: int = 0  # PCG iterations of those (one solve and one mat-vec each)
    secant_pairs: int = 0  # secant pairs stored (solvers.quasi_newton)
    fallbacks: dict = field(default_factory=dict)  # Hessian mode -> times it was needed
    history: list = field(default_factory=list)
    message: str = ""

    @property
    def ok(self) -> bool:
        return self.status.ok


HESSIAN_MODES = ("exact", "projected", "projected_no_pressure")

#: What a hint after a numerical failure says (the iterate left the physical range).
FAILURE_HINT = (
    "Try more load steps or a smaller time step; if it persists, check the loads and material "
    "constants (units, a load far beyond what the part can carry)."
)


# objective(u, order, hessian_mode) -> (energy, gradient, hessian_data)
Objective = Callable[[np.ndarray, int, str], tuple]
# diagnose(u) -> (an element is inverted, text for the message)
Diagnose = Callable[[np.ndarray], tuple[bool, str]]


def _fail(res: NewtonResult, u, status: ExitStatus, text: str, diagnose: Diagnose | None) -> NewtonResult:
    inverted, where = diagnose(u) if diagnose else (False, "")
    if inverted:  # the iterate left the admissible set: name that, whatever failed first
        status = ExitStatus.INVERTED_ELEMENT
    res.u, res.status, res.message = u, status, (text + " " + where).strip()
    return res


def minimize(
    objective: Objective,
    u0: np.ndarray,
    linear_solver,
    force_scale: float,
    options: NewtonOptions | None = None,
    context: str = "",
    diagnose: Diagnose | None = None,
    length_scale: float = 1.0,
    conservative: bool = True,
    nonconservative_gradient: Callable[[np.ndarray], np.ndarray] | None = None,
    factor_key: object = None,
    matrix: Callable[[np.ndarray], object] | None = None,
    held: bool | None = None,
    memory: SecantMemory | None = None,
    rotations: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
) -> NewtonResult:
    """Minimise (or, with non-conservative terms, solve g = 0 for) the objective from u0.

    conservative=False: the Newton step need not be an energy descent; the line search uses
    nonconservative_gradient(u) (the reduced gradient of the non-conservative terms alone) to
    freeze their loads (see the module docstring).
    factor_key: what the Newton matrix depends on besides u (e.g. the integrator and dt); with
    options.reuse_across_solves a factorisation the solver holds for the same key is reused.
    matrix: Hessian values -> a sparse matrix (for the PCG mat-vecs of options.krylov).
    held: whether the solver's present factorisation is an earlier Newton matrix of this
    problem that may be reused (the caller checked it); None: decided by factor_key.
    memory: the secant pairs of that factorisation (kept by the caller across solves); by
    default a new SecantMemory(options.secant_pairs).
    rotations(u_anchor, u): the per-node rotations (m, 9) from the configuration where the held
    factor was made to u; with options.rotate_factor the chord steps use the rotated factor
    (solvers.rotated_factor)."""
    opt = options or NewtonOptions()
    first_mode = opt.hessian
    if first_mode not in HESSIAN_MODES:
        raise ValueError(f"NewtonOptions.hessian must be one of {HESSIAN_MODES}, got {first_mode!r}")
    res = NewtonResult(u0.copy())
    u = u0.copy()
    t0 = time.perf_counter()
    # The Hessian is assembled only once the gradient shows it is needed: the last
    # evaluation of a converged step is gradient-only (saves one of ~3 assemblies per step).
    try:
        E, g, _ = objective(u, 1, first_mode)
    except Exception as exc:
        if not is_numerical(exc):
            raise
        return _fail(res, u, ExitStatus.NON_FINITE, _error_text(context, exc, 0), diagnose)
    res.assembly_s += time.perf_counter() - t0
    if not np.isfinite(E) or not np.all(np.isfinite(g)):
        return _fail(
            res,
            u,
            ExitStatus.NON_FINITE,
            f"{context}: the initial guess has infinite or NaN energy or forces (an inverted "
            f"element?). {FAILURE_HINT}",
            diagnose,
        )
    tol = max(opt.rtol * max(force_scale, float(np.linalg.norm(g))), opt.atol)
    res.tolerance = tol
    # held: the solver holds a factorisation of an earlier Newton matrix of this problem.
    if held is None:
        held = (
            opt.reuse_across_solves
            and factor_key is not None
            and getattr(linear_solver, "factor_key", None) == factor_key
        )
    spd = getattr(linear_solver, "spd", True)
    use_krylov = opt.krylov and matrix is not None and spd
    mem = memory if memory is not None else SecantMemory(opt.secant_pairs)
    use_secant = conservative and spd and opt.reuse_factor and mem.size > 0
    if not held:
        mem.clear()  # the pairs correct one factorisation only
        mem.anchor = None
    # The held factor carried along the rotations (solvers.rotated_factor): R is computed at
    # this solve's first chord step and kept for the solve, so that the secant pairs correct
    # one fixed inverse R P^-1 R^T; the pairs of an earlier solve, made for another R, go.
    follow = rotations if opt.rotate_factor and spd else None
    rotation: np.ndarray | None = None
    rotation_due = follow is not None
    if follow is not None:
        mem.clear()
    # chord_ok: the held factor still serves as a chord matrix. True after each fresh
    # factorisation, False once a chord step contracts |g| by less than opt.contraction. A
    # factor left by an earlier solve starts as a PCG preconditioner where PCG is available.
    chord_ok = opt.reuse_factor and not use_krylov
    fresh_only = False  # the last chord / PCG step found no decrease: factor this iteration
    for it in range(opt.max_iterations + 1):
        gnorm = float(np.linalg.norm(g))
        res.history.append(gnorm)
        if not np.isfinite(gnorm):
            return _fail(
                res,
                u,
                ExitStatus.NON_FINITE,
                f"{context}: NaN in the residual at Newton iteration {it}. {FAILURE_HINT}",
                diagnose,
            )
        if gnorm <= tol and it >= opt.min_iterations:
            res.u, res.iterations, res.residual = u, it, gnorm
            return res
        if it == opt.max_iterations:
            break
        d = None
        chord = held and chord_ok and not fresh_only
        pcg = False
        if chord:
            t2 = time.perf_counter()
            base = linear_solver.solve
            if rotation_due and follow is not None and mem.anchor is not None:
                rotation, rotation_due = follow(mem.anchor, u), False
            if rotation is not None:
                base = rotated_solve(base, rotation)
            d = -(mem.apply(g, base) if use_secant else base(g))
            res.solve_s += time.perf_counter() - t2
            slope = float(g @ d)
            if np.all(np.isfinite(d)) and (slope < 0 or not getattr(linear_solver, "spd", True)):
                res.reused += 1
            else:
                d, chord, chord_ok = None, False, False
        if d is None:
            try:
                t1 = time.perf_counter()
                H = objective(u, 2, first_mode)[2]
                res.assembly_s += time.perf_counter() - t1
                if held and use_krylov and matrix is not None and not fresh_only:
                    t2 = time.perf_counter()
                    d, slope, k = krylov_direction(
                        matrix(H),
                        g,
                        linear_solver,
                        max(opt.krylov_rtol * gnorm, 0.1 * tol),
                        opt.krylov_maxiter,
                    )
                    res.solve_s += time.perf_counter() - t2
                    res.krylov_iterations += k
                    res.krylov_steps += d is not None
                    pcg = d is not None
                if d is None:
                    modes = HESSIAN_MODES[HESSIAN_MODES.index(first_mode) :]
                    d, slope = newton_direction(objective, u, g, H, modes, linear_solver, res)
                    held = d is not None
                    chord_ok = opt.reuse_factor
                    linear_solver.factor_key = factor_key if held else None
                    mem.clear()
                    mem.anchor = u.copy() if held else None
                    # Made here: no rotation for the rest of this solve (its iterates move
                    # little from this one).
                    rotation, rotation_due = None, False
            except Exception as exc:
                if not is_numerical(exc):
                    raise
                return _fail(res, u, ExitStatus.NON_FINITE, _error_text(context, exc, it), diagnose)
        if d is None:
            return _fail(
                res,
                u,
                ExitStatus.NOT_POSITIVE_DEFINITE,
                f"{context}: the projected Hessian is not positive definite at Newton iteration {it}: "
                "a rigid-body mode is not constrained (fix more nodes) or an element collapsed.",
                diagnose,
            )
        t3 = time.perf_counter()
        frozen = None
        if not conservative and nonconservative_gradient is not None:
            frozen = float(nonconservative_gradient(u) @ d)
        alpha, found, accepted = line_search(
            objective, u, d, E, g, slope, first_mode, opt, conservative, res, frozen
        )
        if not found and (chord or pcg):
            # A step with an earlier factorisation found no decrease (e.g. the residual merit
            # of an unsymmetric problem, where only the exact Newton step is sure to descend):
            # redo this iterate with a fresh factorisation.
            res.assembly_s += time.perf_counter() - t3
            chord_ok, fresh_only = False, True
            res.history.pop()
            continue
        fresh_only = False
        if not found:
            res.assembly_s += time.perf_counter() - t3
            # No decrease found; accept when already at the round-off level of the energy.
            if gnorm <= 1e3 * tol:
                res.u, res.iterations, res.residual = u, it, gnorm
                return res
            what = "energy" if conservative else "residual"
            return _fail(
                res,
                u,
                ExitStatus.LINE_SEARCH_FAILED,
                f"{context}: the line search found no {what} decrease at Newton iteration {it} "
                f"(|g| = {gnorm:.3e} N, tolerance {tol:.3e} N). Try a smaller time step, more "
                "load steps, or a finer mesh.",
                diagnose,
            )
        u = u + alpha * d
        g_old = g
        if accepted is not None:  # the line search evaluated energy and gradient there
            E, g = accepted
        else:
            try:
                E, g, _ = objective(u, 1, first_mode)
            except Exception as exc:
                if not is_numerical(exc):
                    raise
                return _fail(res, u, ExitStatus.NON_FINITE, _error_text(context, exc, it + 1), diagnose)
        res.assembly_s += time.perf_counter() - t3
        if use_secant and held:
            res.secant_pairs += mem.push(alpha * d, g - g_old)
        if chord and chord_is_poor(gnorm, float(np.linalg.norm(g)), opt):
            chord_ok = False  # a poor chord matrix here: PCG with it, or a fresh factorisation
        if alpha * float(np.abs(d).max(initial=0.0)) <= opt.xtol * length_scale:
            # The update is at the round-off level of the coordinates: the residual cannot
            # be reduced further in floating point.
            res.u, res.iterations, res.residual = u, it + 1, float(np.linalg.norm(g))
            res.history.append(res.residual)
            return res
    res.iterations = opt.max_iterations
    res.residual = res.history[-1]
    return _fail(
        res,
        u,
        ExitStatus.MAX_ITERATIONS,
        f"{context}: Newton did not converge in {opt.max_iterations} iterations "
        f"(|g| = {res.history[-1]:.3e} N, tolerance {tol:.3e} N; history "
        f"{[f'{h:.2e}' for h in res.history[-5:]]}). Try a smaller time step or more load steps.",
        diagnose,
    )


def _error_text(context: str, exc: BaseException, it: int) -> str:
    return (
        f"{context}: {type(exc).__name__} at Newton iteration {it} ({exc}): the iterate left the "
        f"range where the model can be evaluated. {FAILURE_HINT}"
    )
