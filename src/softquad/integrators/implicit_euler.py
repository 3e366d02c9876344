"""Converged implicit (backward) Euler as an incremental potential (design.md "Numerics"):
    x1 = argmin 1/(2h^2)|x - x0 - h v0|_M^2 + E(x) + 1/(2h) (x - x0)^T C (x - x0),
    v1 = (x1 - x0)/h,  C = alpha M + beta K(x0)   (Rayleigh damping as a dissipation term).
Stationarity gives M (v1 - v0)/h = f(x1) - C v1: backward Euler, solved to tolerance. Loads are
taken at the end of the step (the control given is the one at t + h).

Across steps (issue 11). ImplicitEuler() holds the factorisation from step to step by default
(newton=None means NewtonOptions(**HOLD_ACROSS_STEPS), solvers.newton): on a 27.6k-tet block
with a cavity (benchmarks/bench_block.py, BENCHMARKS.md session 9) a step took 71-78 ms against
251-292 ms with NewtonOptions(), one factorisation per step. Pass newton=NewtonOptions() for
the per-step policy, under which a step is a function of its inputs alone. With the held
factor a step depends on the steps before it at the Newton tolerance: the same run repeats bit
for bit, and a run resumed from a checkpoint repeats the uninterrupted one bit for bit only
where the loop makes the plant forget what it held at each checkpoint (softquad.simulate calls
FemPlant.restart_point, which calls forget()). The parts:
  NewtonOptions.reuse_across_solves: the factorisation (and the secant pairs) the previous step
      left is the chord matrix / PCG preconditioner of this one. It is reused only when this
      step continues from the very State object the integrator returned last, on the same
      solver, whose factorisation count has not moved since, with the same dt and Hessian
      mode. Anything else (a restored or edited state, another system, another integrator's
      factorisation, a dt change, a failed step) gets a fresh factorisation, so a restored run
      repeats a fresh integrator's run from that state bit for bit. Within the step the
      Newton factor policy decides when to refactor (solvers.newton "Fewer factorisations").
  predictor: the first Newton iterate. "velocity": x0 + h v0, the inertia term's own
      predicted position. "acceleration": x0 + h (2 v0 - v_prev), constant acceleration from
      the previous step (v_prev its start velocity), when the step continues from the last one
      as above, else "velocity". "previous": x0. None (the default): "acceleration" when the
      options hold the factor across steps, else "velocity" (the pairings measured). Where the
      extrapolated iterate cannot be evaluated (an element inverted by a sudden change of
      motion), the step starts again from x0 + h v0. The minimiser (and so the converged
      state, to the tolerance) does not depend on the predictor; only the iteration count
      does. Measured (bench_step.py, coarse arm, one factorisation per step): "acceleration"
      cuts the Newton iterations from 4.80 to 3.45 per step (initial |g| 2.6e6 -> 6.9e5
      tolerances); "previous" starts at a smaller |g| (3.3e5) but needs 5.0. On the paper arm
      it did not help with one factorisation per step (5.17 -> 5.83); with the held factor it
      is the measured pairing (HOLD_ACROSS_STEPS).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from softquad.integrators.base import NewtonIntegrator, StepReport, check_dt, timed
from softquad.model.state import Control, State
from softquad.physics.elasticity import ElasticityTerm
from softquad.physics.inertia import InertiaTerm, RayleighDampingTerm
from softquad.physics.term import Term, TermInputs
from softquad.solvers.newton import HOLD_ACROSS_STEPS, NewtonOptions
from softquad.solvers.quasi_newton import SecantMemory
from softquad.solvers.status import ExitStatus
from softquad.system.system import System

__all__ = ["PREDICTORS", "ImplicitEuler", "rayleigh_damping_term"]

PREDICTORS = ("velocity", "acceleration", "previous")


def rayleigh_damping_term(system: System, state: State, u0, h: float) -> RayleighDampingTerm | None:
    """C = alpha M + beta K(x0), K the projected elastic tangent at the start of the step."""
    m = system.model
    if m.rayleigh_mass == 0 and m.rayleigh_stiffness == 0:
        return None
    C = m.rayleigh_mass * system.mass_data
    if m.rayleigh_stiffness:
        elastic = [t for t in system.terms if isinstance(t, ElasticityTerm)]
        K = system.evaluate_at(state.positions, 2, "projected", terms=elastic).H
        C = C + m.rayleigh_stiffness * K
    return RayleighDampingTerm(system.assembler.csr(C), C, u0, h)


def _same_key(held: tuple, now: tuple) -> bool:
    """Whether a factorisation made for (dt, Hessian mode) `held` serves a step of `now`. The
    dt compare with a relative tolerance of 1e-9: a schedule's steps t(k+1) - t(k) differ from
    each other in the last bits (0.01 and 0.010000000000000009), which changes M / dt^2 at
    round-off only, and an exact compare refactored at every such step (ad hoc: the coarse tet4
    CLI run took 0.57 factorisations per step, 1.14 Newton iterations)."""
    return (
        len(held) == len(now) == 2
        and held[1] == now[1]
        and math.isclose(held[0], now[0], rel_tol=1e-9, abs_tol=0.0)
    )


def _unusable_start(r) -> bool:
    """The Newton solve failed at its first iterate, which could not be evaluated (an inverted
    element or a non-finite energy), before any factorisation."""
    return (
        r.iterations == 0
        and r.factorizations == 0
        and r.status in (ExitStatus.NON_FINITE, ExitStatus.INVERTED_ELEMENT)
    )


@dataclass
class _LastStep:
    """What the integrator remembers of its last converged step (module docstring)."""

    state: State  # the State it returned: a step continues only from this very object
    v_start: np.ndarray  # reduced velocity at that step's start (the "acceleration" predictor)
    solver: object | None = None  # the solver holding that step's factorisation ...
    generation: int | None = None  # ... its factorisation count right after the step
    key: tuple = ()  # (dt, Hessian mode) of that factorisation
    memory: SecantMemory | None = None


class ImplicitEuler(NewtonIntegrator):
    def __init__(
        self,
        newton: NewtonOptions | None = None,
        linear_solver: str | None = None,
        hessian: str | None = None,
        predictor: str | None = None,
    ):
        # The default holds the factorisation across steps (module docstring).
        super().__init__(newton or NewtonOptions(**HOLD_ACROSS_STEPS), linear_solver, hessian)
        if predictor is None:
            predictor = "acceleration" if self.newton.reuse_across_solves else "velocity"
        if predictor not in PREDICTORS:
            raise ValueError(f"ImplicitEuler predictor must be one of {PREDICTORS}, got {predictor!r}")
        self.predictor = predictor
        self._last: _LastStep | None = None

    def forget(self) -> None:
        """Drop the factorisation and history held from the last step (the next step starts
        fresh, as a new integrator would)."""
        self._last = None

    def step(self, system: System, state: State, control: Control, dt: float) -> tuple[State, StepReport]:
        t0 = timed()
        h = check_dt(dt)
        control = system.checked_control(control)
        u0 = system.reduced(state.positions)
        v0 = system.reduced_velocity(state.velocities)
        u_pred = u0 + h * v0
        extra: list[Term] = [InertiaTerm(system.mass_reduced, system.mass_data, u_pred, h)]
        damping = rayleigh_damping_term(system, state, u0, h)
        if damping is not None:
            extra.append(damping)

        def inputs_at(u):
            return TermInputs(system.positions(u), u, control, 1.0, h, state.positions, state.velocities)

        scale = self.force_scale(system, TermInputs(state.positions, u0, control, 1.0, h))
        # The inertia of the predicted motion also sets the force scale.
        scale += float(np.linalg.norm(system.mass_reduced @ v0)) / h
        last = self._last if self._last is not None and self._last.state is state else None
        self._last = None  # set again below after a converged step
        conservative = all(t.conservative for t in (*system.terms, *extra))
        solver = self.solver(system, symmetric=conservative)
        key = (h, self.newton.hessian)
        held = (
            self.newton.reuse_across_solves
            and last is not None
            and last.solver is solver
            and last.generation is not None
            and getattr(solver, "generation", None) == last.generation
            and _same_key(last.key, key)
        )
        memory = last.memory if held and last is not None and last.memory is not None else None
        if memory is None:
            memory = SecantMemory(self.newton.secant_pairs)
        start = u_pred
        if self.predictor == "previous":
            start = u0
        elif self.predictor == "acceleration" and last is not None:
            start = u_pred + h * (v0 - last.v_start)
        r = None
        # The extrapolated start, and x0 + h v0 where the extrapolated one cannot be evaluated.
        starts = [start] if start is u_pred else [start, u_pred]
        for first in starts:
            r = self.minimize(
                system,
                inputs_at,
                first,
                scale,
                f"implicit Euler step at t = {state.time:.6g} s (dt = {h:g} s)",
                1.0,
                extra,
                factor_key=("implicit_euler", h, self.newton.hessian),
                held=held if self.newton.reuse_across_solves else None,
                memory=memory,
            )
            if r.ok or not _unusable_start(r):
                break
        assert r is not None
        if not r.ok:
            return state, StepReport.from_newton(r, timed() - t0)
        x1 = system.positions(r.u)
        v1 = (x1 - state.positions) / h
        new = State(x1, v1, state.time + h, state.frame)
        self._last = _LastStep(new, v0)
        if self.newton.reuse_across_solves and (held or r.factorizations > 0):
            # The solver now holds this step's factorisation (or the one it continued with).
            self._last.solver, self._last.key, self._last.memory = solver, key, memory
            self._last.generation = getattr(solver, "generation", None)
        return new, StepReport.from_newton(r, timed() - t0)
