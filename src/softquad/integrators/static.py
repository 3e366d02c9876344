"""Static equilibrium, u = argmin E_int(u) + E_ext(u), with load stepping.

The load ramp is this integrator's business: over `load_steps` steps the load factor s goes
k/n, k = 1..n, and scales gravity, point loads, prescribed displacements and the control's
cavity pressures together; each load step is a converged Newton solve started from the last.
`solve` is one load level (what a pressure schedule with a pseudo-time uses).
"""

from __future__ import annotations

import numpy as np

from softquad.errors import SceneError
from softquad.integrators.base import NewtonIntegrator, StepReport, timed
from softquad.model.state import Control, State
from softquad.physics.term import TermInputs
from softquad.solvers.newton import NewtonResult
from softquad.solvers.status import ExitStatus
from softquad.system.system import System

__all__ = ["Static"]


class Static(NewtonIntegrator):
    def __init__(self, load_steps: int = 1, **kw):
        super().__init__(**kw)
        if not (isinstance(load_steps, int | np.integer) and load_steps >= 1):
            raise SceneError(f"load_steps must be an integer >= 1, got {load_steps!r}")
        self.load_steps = int(load_steps)

    def step(
        self, system: System, state: State, control: Control, dt: float = 0.0
    ) -> tuple[State, StepReport]:
        """Equilibrium under `control`, ramped over load_steps; time advances by dt."""
        t0 = timed()
        control = system.checked_control(control)
        n = self.load_steps
        results: list[NewtonResult] = []
        for k in range(1, n + 1):
            s = k / n
            new, rep = self.solve(
                system, state, control.with_pressures(s * control.cavity_pressures), s, f"load step {k}/{n}"
            )
            results.append(rep.load_steps[0])
            if not rep.ok:
                return state, _combined(results, timed() - t0)
            state = new
        return state.at_time(state.time + dt), _combined(results, timed() - t0)

    def solve(
        self,
        system: System,
        state: State,
        control: Control,
        load_scale: float = 1.0,
        label: str = "load step 1/1",
    ) -> tuple[State, StepReport]:
        """One static solve at a load level: gravity, point loads and prescribed displacements
        times `load_scale`, the control's pressures as given."""
        t0 = timed()
        control = system.checked_control(control)
        u = system.reduced(state.positions)
        s = float(load_scale)

        def inputs_at(uu):
            return TermInputs(system.positions(uu, s), uu, control, load_scale=s)

        scale = self.force_scale(system, inputs_at(u))
        r = self.minimize(
            system,
            inputs_at,
            u,
            scale,
            f"static {label} (load factor {s:.3g})",
            s,
            factor_key=("static", self.newton.hessian),
        )
        new = state
        if r.ok:
            new = State(system.positions(r.u, s), np.zeros_like(state.positions), state.time, state.frame)
        return new, _combined([r], timed() - t0)


def _combined(results: list[NewtonResult], wall_s: float) -> StepReport:
    last = results[-1]
    return StepReport(
        last.status if last.status is not ExitStatus.CONVERGED else ExitStatus.CONVERGED,
        sum(r.iterations for r in results),
        last.residual,
        last.tolerance,
        wall_s,
        sum(r.assembly_s for r in results),
        sum(r.factor_s for r in results),
        sum(r.solve_s for r in results),
        last.message,
        sum(r.factorizations for r in results),
        tuple(results),
        sum(r.reused for r in results),
        sum(r.krylov_steps for r in results),
        sum(r.krylov_iterations for r in results),
    )


class StaticLoadPath(Static):
    """A static load path as a time series: the state's time is the load factor s, and a step
    of size ds solves the equilibrium at s + ds (gravity, point loads and prescribed
    displacements times s; the control's pressures as given, e.g. a schedule read at s).
    This is how a static scene runs in the one simulation loop."""

    def __init__(self, n_steps: int = 1, **kw):
        super().__init__(1, **kw)
        self.n_steps = int(n_steps)

    def step(
        self, system: System, state: State, control: Control, dt: float = 0.0
    ) -> tuple[State, StepReport]:
        s = state.time + dt
        k = int(round(s * self.n_steps))
        new, report = self.solve(system, state, control, s, f"load step {k}/{self.n_steps}")
        return new.at_time(s) if report.ok else state, report
