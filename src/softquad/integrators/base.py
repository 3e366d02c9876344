"""What every integrator shares: the step report, the Newton set-up on a System, diagnostics.

An integrator implements  step(system, state, control, dt) -> (State, StepReport).  It keeps no
hidden physics state (a System's solver caches its symbolic factorisation; nothing else
persists), and it never raises for a failed solve: the report's ExitStatus says what happened,
and report.raise_for_status() turns a failure into a ConvergenceError (what plants do).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from softquad.errors import ConvergenceError, SceneError
from softquad.model.state import Control, State
from softquad.physics.elasticity import ElasticityTerm
from softquad.physics.pressure import CavityPressureTerm
from softquad.physics.term import TermInputs
from softquad.solvers.newton import NewtonOptions, NewtonResult, minimize
from softquad.solvers.status import ExitStatus
from softquad.system.system import System

__all__ = ["ExitStatus", "Integrator", "StepReport", "check_dt"]


@dataclass(frozen=True)
class StepReport:
    """How one step went: status, Newton iterations, final residual (N) and its tolerance,
    wall time and its parts (s), and the message of a failure."""

    status: ExitStatus
    iterations: int = 0
    residual: float = 0.0
    tolerance: float = 0.0
    wall_s: float = 0.0
    assembly_s: float = 0.0
    factor_s: float = 0.0
    solve_s: float = 0.0
    message: str = ""
    factorizations: int = 0
    load_steps: tuple[NewtonResult, ...] = field(default=(), repr=False)
    reused: int = 0  # chord iterations (a solve with an earlier factorisation, no Hessian)
    krylov_steps: int = 0  # Newton steps solved by PCG preconditioned with an earlier factor
    krylov_iterations: int = 0  # their PCG iterations

    @property
    def ok(self) -> bool:
        return self.status.ok

    def raise_for_status(self) -> None:
        if not self.ok:
            raise ConvergenceError(self.message or f"step failed: {self.status.value}", report=self)

    @classmethod
    def from_newton(cls, r: NewtonResult, wall_s: float) -> StepReport:
        return cls(
            r.status,
            r.iterations,
            r.residual,
            r.tolerance,
            wall_s,
            r.assembly_s,
            r.factor_s,
            r.solve_s,
            r.message,
            r.factorizations,
            reused=r.reused,
            krylov_steps=r.krylov_steps,
            krylov_iterations=r.krylov_iterations,
        )


class Integrator(Protocol):
    def step(self, system: System, state: State, control: Control, dt: float) -> tuple[State, StepReport]: ...


def check_dt(dt: float) -> float:
    if not (np.isfinite(dt) and dt > 0):
        raise SceneError(f"time step dt must be a positive number of seconds, got {dt!r}")
    return float(dt)


class NewtonIntegrator:
    """Shared machinery of the integrators that minimise with Newton on a System."""

    def __init__(
        self,
        newton: NewtonOptions | None = None,
        linear_solver: str | None = None,
        hessian: str | None = None,
    ):
        self.newton = newton or NewtonOptions()
        if hessian is not None:
            from dataclasses import replace

            self.newton = replace(self.newton, hessian=hessian)
        self.linear_solver_name = linear_solver

    def solver(self, system: System, symmetric: bool = True):
        return system.linear_solver(self.linear_solver_name, symmetric, self.newton.factor_precision)

    @staticmethod
    def diagnose(system: System, prescribed_scale: float):
        def diagnose(u: np.ndarray) -> tuple[bool, str]:
            jmin, where = system.min_jacobian(system.positions(u, prescribed_scale))
            if jmin <= 0:
                return True, f"An element is inverted (det F = {jmin:.3g} in {where})."
            return False, f"Smallest det F = {jmin:.3g} ({where})."

        return diagnose

    @staticmethod
    def force_scale(system: System, inputs: TermInputs) -> float:
        """|external load| + |pressure load| at the inputs: what `rtol` is relative to."""
        external = [t for t in system.terms if not isinstance(t, (ElasticityTerm, CavityPressureTerm))]
        g_ext = system.evaluate(inputs, 1, terms=external).g
        scale = float(np.linalg.norm(g_ext))
        if system.cavity_term is not None:
            scale += float(np.linalg.norm(system.evaluate(inputs, 1, terms=[system.cavity_term]).g))
        return scale

    def minimize(
        self,
        system: System,
        inputs_at,
        u0: np.ndarray,
        scale: float,
        context: str,
        prescribed_scale: float,
        extra_terms=(),
        factor_key: object = None,
        held: bool | None = None,
        memory=None,
    ) -> NewtonResult:
        """Newton on the system's terms plus `extra_terms`; inputs_at(u) -> TermInputs.
        held, memory: see solvers.newton.minimize (the caller vouches for the held factor)."""
        conservative = all(t.conservative for t in (*system.terms, *extra_terms))
        nonconservative = [t for t in (*system.terms, *extra_terms) if not t.conservative]

        def objective(u, order, mode):
            ev = system.evaluate(inputs_at(u), order, mode, extra_terms)
            return ev.energy, ev.gradient, ev.hessian

        def nonconservative_gradient(u):
            return system.evaluate(inputs_at(u), 1, terms=nonconservative).gradient

        return minimize(
            objective,
            u0,
            self.solver(system, symmetric=conservative),
            scale,
            self.newton,
            context=context,
            diagnose=self.diagnose(system, prescribed_scale),
            length_scale=system.length_scale,
            conservative=conservative,
            nonconservative_gradient=nonconservative_gradient if nonconservative else None,
            factor_key=factor_key,
            matrix=system.assembler.csr,
            held=held,
            memory=memory,
            rotations=self.rotations(system) if self.newton.rotate_factor else None,
        )

    @staticmethod
    def rotations(system: System):
        """(u_anchor, u) -> the per-node rotations between the two configurations, or None
        where the system's unknowns are not whole nodes (system.node_rotations)."""
        nr = system.node_rotations
        if nr is None:
            return None

        def rotations(u_anchor, u):
            return nr.rotations(system.positions(u_anchor), system.positions(u))

        return rotations


def timed() -> float:
    return time.perf_counter()
