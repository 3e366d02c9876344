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
own (k_Q / k_T = 13 mm lever). At the coarse trim the eigenvalues of I - A^-1 J are 2.54
(eigenvector (1, -1, 1, -1) / 2, the pair difference), 0.23, 0.16 and 0.16: once the arms
have settled, a pair difference makes -1.54 times the yaw moment A predicts. The fixed point
diverged: the pair difference went 0.011, 0.13, 0.48, 1.45, 5.3 N over the iterations, until
a static solve under 8 N on one pair inverted an element. On the tiny mesh the largest
eigenvalue is 0.01; with its moduli divided by 9, which bends it as far as the coarse mesh,
it is 0.31. So the effect depends on how the mesh twists, not only on how far it bends.

So the trim solves r(T) = 0 by Newton's method. The first Jacobian is by forward differences,
one static solve per rotor from the settled shape; later ones are Broyden updates. The
Jacobian is recomputed whenever an iteration fails to halve the scaled residual. Every
static solve goes through the arms' own `settle` (its load ramp from the last loads).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softquad.errors import SceneError
from softquad.quad.allocation import allocation_matrix
from softquad.quad.dynamics import HubState

__all__ = ["HoverTrimProblem", "TrimResult", "difference_jacobian", "fixed_point_gain", "solve_hover_trim"]


class TrimResult:
    """The converged trim: thrusts (N), their residual r (N, N m, N m, N m) and the work done."""

    def __init__(self, thrusts: np.ndarray, residual: np.ndarray, settles: int, iterations: int):
        self.thrusts = thrusts
        self.residual = residual
        self.settles = settles
        self.iterations = iterations


class HoverTrimProblem:
    """r(T) of a Quadrotor with soft arms, level and at rest, the hub held (module docstring).

    The arms settle with the hub held at rest under gravity (Quadrotor.settle(held=True)), so
    that r depends on T alone; at the trim the whole vehicle's rigid-body acceleration is
    zero, so these are also the loads of the free hover."""

    def __init__(self, quad: Any, pressures: np.ndarray | None = None):
        self.quad = quad
        self.pressures = pressures
        rotor = quad.params.rotor
        self.thrust_coefficient = rotor.thrust_coefficient
        self.kappa = rotor.torque_to_thrust_m
        self.weight = np.array([quad.total_mass * quad.params.gravity_m_s2, 0.0, 0.0, 0.0])
        #: m, scales the moment rows (N m) into newtons for the residual norm
        self.lever_m = float(np.linalg.norm(quad.nominal_rotor_positions(), axis=1).mean())
        self.settles = 0  # static solves so far (calls of residual)

    def speeds(self, thrusts: np.ndarray) -> np.ndarray:
        return np.sqrt(np.asarray(thrusts, float) / self.thrust_coefficient)

    def allocation(self) -> np.ndarray:
        """A (4, n) for the arms' current shape (rows f, Mx, My, Mz per newton of thrust)."""
        q = self.quad
        return allocation_matrix(q.rotor_positions(), q.rotor_axes(), q.spin, self.kappa)

    def residual(self, thrusts: np.ndarray) -> np.ndarray:
        """Settle the arms under `thrusts` (N); r = A(x) T - [m g, 0, 0, 0] for the settled shape."""
        level = np.array([1.0, 0.0, 0.0, 0.0])
        state = HubState(np.zeros(3), level, np.zeros(3), np.zeros(3), self.speeds(thrusts))
        self.quad.settle(state, self.pressures, held=True)
        self.settles += 1
        return self.allocation() @ thrusts - self.weight

    def save(self, thrusts: np.ndarray) -> tuple:
        """The arms settled at `thrusts` (the current shape), to come back to with restore."""
        q = self.quad
        arms = q.arms.save_state() if hasattr(q.arms, "save_state") else None
        return arms, q.root_force, q.root_torque, q._settled, np.array(thrusts, dtype=float)

    def restore(self, saved: tuple) -> None:
        q = self.quad
        if saved[0] is None:  # an ArmSet without save_state: settle again at those thrusts
            self.residual(saved[4])
            return
        q.arms.restore_state(saved[0])
        q.root_force, q.root_torque, q._settled = saved[1:4]
        q._model = None


def solve_hover_trim(
    problem: HoverTrimProblem,
    thrusts: np.ndarray,
    tol: float = 1e-10,
    max_iterations: int = 20,
    fd_step: float = 1e-4,
) -> TrimResult:
    """Thrusts T (N) with r(T) = 0, by Newton from the guess `thrusts` (module docstring).

    Converged when the Newton update changes every thrust by at most 2 tol max(T), i.e. every
    rotor speed by tol relative (T ~ Omega^2), or when an update below _FINE of the thrust no
    longer reduces r (the resolution of the static solves); the arms are left settled at the
    returned thrusts. Raises SceneError naming the residual if it does not converge."""
    scale = np.array([1.0, 1.0 / problem.lever_m, 1.0 / problem.lever_m, 1.0 / problem.lever_m])
    T = np.asarray(thrusts, dtype=float).copy()
    r = problem.residual(T)
    if not np.any(r):  # e.g. no gravity: no thrust, and nothing to solve
        return TrimResult(T, r, problem.settles, 0)
    J: np.ndarray | None = None
    for it in range(max_iterations):
        if J is None:
            J = difference_jacobian(problem, T, r, fd_step)
        dT = -np.linalg.solve(J, r)
        if np.abs(dT).max() <= 2.0 * tol * np.abs(T).max():
            return TrimResult(T, r, problem.settles, it)
        fine = np.abs(dT).max() <= _FINE * np.abs(T).max()
        before = problem.save(T) if fine else None
        T_new, r_new = _damped_step(problem, T, dT, r, scale, fine)
        if before is not None and np.linalg.norm(scale * r_new) >= np.linalg.norm(scale * r):
            # A step this short that does not reduce r: r is at the resolution of the static
            # solves (see _FINE), and T is as good as they can tell.
            problem.restore(before)
            return TrimResult(T, r, problem.settles, it)
        if np.linalg.norm(scale * r_new) > 0.5 * np.linalg.norm(scale * r) and not fine:
            J = None  # poor progress: a fresh difference Jacobian at the new point
        elif not fine:  # Broyden's "good" update: J dT = r_new - r afterwards
            J = J + np.outer(r_new - r - J @ dT, dT) / float(dT @ dT)
        T, r = T_new, r_new
    raise SceneError(
        f"hover trim: no convergence in {max_iterations} Newton iterations (thrusts "
        f"{T.round(6).tolist()} N, residual {r.tolist()} N / N m); try more iterations or stiffer arms"
    )


#: A Newton update below this fraction of the thrust is near the resolution of r: the static
#: solves stop at |g| <= 1e-7 of their force scale, so r carries noise of about that relative
#: size. Such a step is taken in full, and it updates no Jacobian (a secant that short would
#: difference the noise).
_FINE = 1e-6


def _damped_step(problem, T, dT, r, scale, fine: bool) -> tuple[np.ndarray, np.ndarray]:
    """T + a dT and its residual, a = 1, 1/2, ... until every thrust is positive and the scaled
    residual does not grow (a guard for a Jacobian taken far from the trim)."""
    a = 1.0
    for _ in range(8):
        T_new = T + a * dT
        if np.all(T_new > 0):
            r_new = problem.residual(T_new)
            if fine or np.linalg.norm(scale * r_new) <= np.linalg.norm(scale * r):
                return T_new, r_new
        a *= 0.5
    raise SceneError(
        f"hover trim: no Newton step from thrusts {T.round(6).tolist()} N reduces the residual "
        f"{r.tolist()} N / N m; the arms may be too soft to hover with these rotors"
    )


def difference_jacobian(
    problem: HoverTrimProblem, T: np.ndarray, r: np.ndarray, step: float = 1e-4
) -> np.ndarray:
    """J = dr/dT (4, n) by forward differences of relative size `step`, each solve started from
    the settled shape at T, which is restored afterwards; r = r(T), the arms settled there."""
    base = problem.save(T)
    J = np.empty((len(r), len(T)))
    for i in range(len(T)):
        h = step * max(abs(T[i]), float(np.abs(T).mean()))
        Ti = T.copy()
        Ti[i] += h
        J[:, i] = (problem.residual(Ti) - r) / h
        problem.restore(base)
    return J


def fixed_point_gain(problem: HoverTrimProblem, T: np.ndarray, step: float = 1e-4) -> np.ndarray:
    """Eigenvalues of I - A^-1 J at T: the error of the fixed point T <- A(x(T))^-1 w is multiplied
    by this matrix per iteration, so that iteration diverges where one exceeds 1 in modulus.
    Leaves the arms settled at T."""
    r = problem.residual(T)
    A = problem.allocation()
    J = difference_jacobian(problem, T, r, step)
    return np.linalg.eigvals(np.eye(len(T)) - np.linalg.solve(A, J))
