"""The hover trim of a vehicle with soft arms: rotor thrusts and arm shape together.

Hover needs thrusts T (n,) whose wrench, for the poses of the arms *deformed by those thrusts*,
is the weight with zero moment:
    r(T) = A(x(T)) T - [m g, 0, 0, 0] = 0,
with A the allocation matrix (rows f, Mx, My, Mz; softquad.quad.allocation) and x(T) the arms'
static equilibrium under T (their drag torques and gravity included).

Why not the plain fixed point "allocate for the current poses, settle, repeat"
(T <- A(x(T))^-1 w). Linearised, its error goes e <- (I - A^-1 J) e with J = dr/dT, so it
converges only while the arms' shape change barely alters the wrench (A^-1 J near I). On the
coarse arm mesh the yaw row breaks that. A thrust difference between the two spin pairs
changes their drag torques, which bend and twist the arms; the thrust axes then lean
tangentially, and the lean's yaw moment T r beta (r = 0.135 m) outweighs the drag torques'
own (k_Q / k_T = 13 mm lever). Measured on the coarse mesh, the pair difference grew by 3.5x
to 12x per iteration (0.011, 0.13, 0.48, 1.45, 5.3 N) until a static solve under 8 N on one
pair inverted an element. The tiny mesh is about 9x stiffer, the lean is second order in the
compliance, and there the fixed point contracts.

So the trim solves r(T) = 0 by Newton's method. The first Jacobian is by forward differences,
one static solve per rotor from the settled shape; later ones are Broyden updates. The
Jacobian is recomputed whenever an iteration fails to halve the scaled residual. Every
static solve goes through the arms' own `settle` (its load ramp from the last loads).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from softquad.errors import SceneError

__all__ = ["TrimResult", "solve_hover_trim"]


class TrimResult:
    """The converged trim: thrusts (N), their residual r (N, N m, N m, N m) and the work done."""

    def __init__(self, thrusts: np.ndarray, residual: np.ndarray, settles: int, iterations: int):
        self.thrusts = thrusts
        self.residual = residual
        self.settles = settles
        self.iterations = iterations


def solve_hover_trim(
    settle: Callable[[np.ndarray], np.ndarray],
    save: Callable[[], object],
    restore: Callable[[object], None],
    thrusts: np.ndarray,
    lever_m: float,
    tol: float = 1e-10,
    max_iterations: int = 20,
    fd_step: float = 1e-4,
) -> TrimResult:
    """Thrusts T (N) with r(T) = 0, from the guess `thrusts` (module docstring).

    settle(T): settles the arms under the thrusts T and returns r(T) for the settled shape;
    save() / restore(s): the arms' state (the Jacobian's difference solves restart from the
    settled shape). lever_m scales the moment rows (N m / m) into newtons for the residual
    norm. Converged when the Newton update changes every thrust by at most 2 tol max(T), i.e.
    every rotor speed by tol relative (T ~ Omega^2); the arms are left settled at the returned
    thrusts. Raises SceneError naming the residual if it does not converge."""
    scale = np.array([1.0, 1.0 / lever_m, 1.0 / lever_m, 1.0 / lever_m])
    T = np.asarray(thrusts, dtype=float).copy()
    r = settle(T)
    settles = 1
    J: np.ndarray | None = None
    for it in range(max_iterations):
        if J is None:
            J, settles = _difference_jacobian(settle, save, restore, T, r, fd_step), settles + len(T)
        dT = -np.linalg.solve(J, r)
        if np.abs(dT).max() <= 2.0 * tol * np.abs(T).max():
            return TrimResult(T, r, settles, it)
        T_new = T + dT
        if np.any(T_new <= 0):
            raise SceneError(
                f"hover trim: Newton asks for a non-positive thrust {T_new.round(4).tolist()} N; the arms "
                "are too soft to hover with these rotors (check the materials and the mass)"
            )
        r_new = settle(T_new)
        settles += 1
        if np.linalg.norm(scale * r_new) > 0.5 * np.linalg.norm(scale * r):
            J = None  # poor progress: a fresh difference Jacobian at the new point
        else:  # Broyden's "good" update: J dT = r_new - r afterwards
            J = J + np.outer(r_new - r - J @ dT, dT) / float(dT @ dT)
        T, r = T_new, r_new
    raise SceneError(
        f"hover trim: no convergence in {max_iterations} Newton iterations (thrusts "
        f"{T.round(6).tolist()} N, residual {r.tolist()} N / N m); try more iterations or stiffer arms"
    )


def _difference_jacobian(settle, save, restore, T, r, step) -> np.ndarray:
    """J = dr/dT by forward differences, each solve started from the settled shape at T."""
    base = save()
    J = np.empty((len(r), len(T)))
    for i in range(len(T)):
        h = step * T[i]
        Ti = T.copy()
        Ti[i] += h
        J[:, i] = (settle(Ti) - r) / h
        restore(base)
    return J
