"""Static equilibrium and time integrators, all on the reduced (constrained) unknowns.

- static:           u = argmin E_int(u) + E_ext(u), with load stepping.
- implicit_euler:   converged incremental potential (design.md):
      x1 = argmin 1/(2h^2)|x - x0 - h v0|_M^2 + E(x) + 1/(2h) (x - x0)^T C (x - x0),
      v1 = (x1 - x0)/h,  C = alpha M + beta K(x0)   (Rayleigh damping as a dissipation term).
  Stationarity gives M (v1 - v0)/h = f(x1) - C v1: backward Euler, solved to tolerance.
- sofa:             SOFA's EulerImplicitSolver, one linearised solve per step (sofa-notes.md):
      [(1 + h rM) M + h (h + rK) K] dv = h [f(x0) - (h + rK) K v0 - rM M v0],
      v1 = v0 + dv, x1 = x0 + h v1,  pressure a follower load frozen at x0, no pressure stiffness.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from softquad._threads import configure_threads
from softquad.errors import ConvergenceError, SceneError
from softquad.model.model import Model
from softquad.model.state import Control, State
from softquad.model.system import System
from softquad.solvers.linear import NotPositiveDefinite, make_linear_solver
from softquad.solvers.newton import NewtonOptions, NewtonStats, minimize

INTEGRATORS = ("implicit_euler", "sofa")


@dataclass
class StepStats:
    iterations: int
    residual: float
    wall_s: float
    assembly_s: float
    factor_s: float
    solve_s: float


class Simulator:
    """Holds a compiled System and its solver caches; steps are functions of (state, control)."""

    def __init__(
        self,
        model: Model | System,
        linear_solver: str | None = None,
        newton: NewtonOptions | None = None,
        hessian: str | None = None,
        project: bool | None = None,
    ):
        """hessian: the first Newton matrix tried ("exact", "projected", ...; see
        softquad.solvers.newton.HESSIAN_MODES); project=True is shorthand for "projected"."""
        if project is not None and hessian is None:
            hessian = "projected" if project else "exact"
        self.system = model if isinstance(model, System) else System(model)
        configure_threads(self.system.dofmap.n_reduced)
        self.linear = make_linear_solver(self.system.assembler, linear_solver)
        self.newton = newton or NewtonOptions()
        if hessian is not None:
            self.newton = replace(self.newton, hessian=hessian)
        self._mass = self.system.assembler.csr(self.system.mass_data)
        X = self.system.rest_positions
        self.length_scale = float(np.linalg.norm(X.max(axis=0) - X.min(axis=0))) or 1.0

    # ------------------------------------------------------------------ helpers
    def _diagnose(self, load_factor: float) -> Callable[[np.ndarray], str]:
        def diagnose(u: np.ndarray) -> str:
            jmin, where = self.system.min_jacobian(self.system.positions(u, load_factor))
            if jmin <= 0:
                return f"An element is inverted (det F = {jmin:.3g} in {where})."
            return f"Smallest det F = {jmin:.3g} ({where})."

        return diagnose

    def _static_terms(self, u, order, mode, control: Control, f_ext_red):
        sys_ = self.system
        x = sys_.positions(u, control.load_factor)
        E, g, H = sys_.elastic(x, order, project=(mode != "exact"))
        with_ph = mode != "projected_no_pressure"
        Ep, gp, Hp = sys_.pressure(
            x, control.load_factor * control.cavity_pressures, order if with_ph else min(order, 1)
        )
        E += Ep - float(f_ext_red @ u)
        if order >= 1:
            g = g + gp - f_ext_red
        if order >= 2 and with_ph:
            H = H + Hp
        return E, g, H

    def _force_scale(self, x: np.ndarray, control: Control, f_ext_red: np.ndarray) -> float:
        fp = self.system.pressure_force_reduced(x, control.load_factor * control.cavity_pressures)
        return float(np.linalg.norm(f_ext_red) + np.linalg.norm(fp))

    def _pressures(self, control: Control) -> Control:
        p = self.system.check_pressures(control.cavity_pressures)
        return Control(p, control.load_factor)

    # ------------------------------------------------------------------ static
    def static(
        self,
        control: Control | None = None,
        load_steps: int = 1,
        initial: State | None = None,
        callback: Callable[[int, float, State], None] | None = None,
    ) -> tuple[State, list[NewtonStats]]:
        """Static equilibrium, ramping all loads linearly over `load_steps` steps."""
        if load_steps < 1:
            raise SceneError(f"load_steps must be >= 1, got {load_steps}")
        control = self._pressures(control or Control(np.zeros(len(self.system.cavities))))
        sys_ = self.system
        state = initial or sys_.rest_state()
        u = sys_.reduced(state.positions)
        stats = []
        for k in range(1, load_steps + 1):
            s = control.load_factor * k / load_steps
            c = Control(control.cavity_pressures, s)
            f_ext = sys_.dofmap.restrict(sys_.external_force_full(s))
            scale = self._force_scale(sys_.positions(u, s), c, f_ext)

            def obj(uu, order, mode, c=c, f_ext=f_ext):
                return self._static_terms(uu, order, mode, c, f_ext)

            u, st = minimize(
                obj,
                u,
                self.linear,
                scale,
                self.newton,
                context=f"static load step {k}/{load_steps} (load factor {s:.3g})",
                diagnose=self._diagnose(s),
                length_scale=self.length_scale,
            )
            stats.append(st)
            state = State(sys_.positions(u, s), np.zeros_like(state.positions), state.time)
            if callback:
                callback(k, s, state)
        return state, stats

    # ------------------------------------------------------------------ dynamic
    def step(
        self, state: State, control: Control, dt: float, integrator: str = "implicit_euler"
    ) -> tuple[State, StepStats]:
        if not (np.isfinite(dt) and dt > 0):
            raise SceneError(f"time step dt must be a positive number of seconds, got {dt!r}")
        control = self._pressures(control)
        t0 = time.perf_counter()
        if integrator == "implicit_euler":
            new, st = self._implicit_euler(state, control, dt)
        elif integrator == "sofa":
            new, st = self._sofa_step(state, control, dt)
        else:
            raise SceneError(f"unknown integrator {integrator!r}; use one of {INTEGRATORS}")
        st.wall_s = time.perf_counter() - t0
        return new, st

    def _damping_data(self, x0: np.ndarray) -> np.ndarray | None:
        m = self.system.model
        if m.rayleigh_mass == 0 and m.rayleigh_stiffness == 0:
            return None
        C = m.rayleigh_mass * self.system.mass_data
        if m.rayleigh_stiffness:
            C = C + m.rayleigh_stiffness * self.system.elastic(x0, 2, True)[2]
        return C

    def _implicit_euler(self, state: State, control: Control, h: float):
        sys_ = self.system
        u0 = sys_.reduced(state.positions)
        v0 = sys_.dofmap.reduce_displacement(state.velocities.ravel())
        u_pred = u0 + h * v0
        Cdata = self._damping_data(state.positions)
        Cmat = sys_.assembler.csr(Cdata) if Cdata is not None else None
        f_ext = sys_.dofmap.restrict(sys_.external_force_full(control.load_factor))
        M = self._mass

        def obj(u, order, mode):
            E, g, H = self._static_terms(u, order, mode, control, f_ext)
            d = u - u_pred
            Md = M @ d
            E += 0.5 * float(d @ Md) / h**2
            if Cmat is not None:
                du = u - u0
                Cd = Cmat @ du
                E += 0.5 * float(du @ Cd) / h
            if order >= 1:
                g = g + Md / h**2 + (Cd / h if Cmat is not None else 0.0)
            if order >= 2:
                H = H + sys_.mass_data / h**2 + (Cdata / h if Cdata is not None else 0.0)
            return E, g, H

        scale = self._force_scale(state.positions, control, f_ext)
        # The inertia of the predicted motion also sets the force scale.
        scale += float(np.linalg.norm(M @ v0)) / h
        u1, st = minimize(
            obj,
            u_pred,
            self.linear,
            scale,
            self.newton,
            context=f"implicit Euler step at t = {state.time:.6g} s (dt = {h:g} s)",
            diagnose=self._diagnose(control.load_factor),
            length_scale=self.length_scale,
        )
        x1 = sys_.positions(u1, control.load_factor)
        v1 = (x1 - state.positions) / h
        return State(x1, v1, state.time + h), StepStats(
            st.iterations, st.residual, 0.0, st.assembly_s, st.factor_s, st.solve_s
        )

    def _sofa_step(self, state: State, control: Control, h: float):
        sys_ = self.system
        m = sys_.model
        rM, rK = m.rayleigh_mass, m.rayleigh_stiffness
        x0 = state.positions
        v0 = sys_.dofmap.reduce_displacement(state.velocities.ravel())
        t0 = time.perf_counter()
        # SOFA assembles the exact elastic tangent; if that makes the system indefinite we fall
        # back to the projected one (which SOFA cannot do: it would diverge).
        _, g_el, K = sys_.elastic(x0, 2, project=False)
        f_ext = sys_.dofmap.restrict(sys_.external_force_full(control.load_factor))
        f = -g_el + f_ext + sys_.pressure_force_reduced(x0, control.load_factor * control.cavity_pressures)
        M = self._mass
        t1 = time.perf_counter()
        A = (1 + h * rM) * sys_.mass_data + h * (h + rK) * K
        where = f"sofa step at t = {state.time:.6g} s (dt = {h:g} s)"
        hint = "reduce dt, ramp the loads more slowly, or use integrator = 'implicit_euler'"
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(f))):
            raise ConvergenceError(
                f"{where}: non-finite forces or stiffness (an element was "
                f"inverted by the previous step); {hint}"
            )
        try:
            self.linear.factor(A)
        except NotPositiveDefinite:
            _, _, K = sys_.elastic(x0, 2, project=True)
            A = (1 + h * rM) * sys_.mass_data + h * (h + rK) * K
            try:
                self.linear.factor(A)
            except NotPositiveDefinite:
                raise ConvergenceError(f"{where}: the linearised system is singular; {hint}") from None
        t2 = time.perf_counter()
        Kv = sys_.assembler.csr(K) @ v0
        rhs = h * (f - (h + rK) * Kv - rM * (M @ v0))
        dv = self.linear.solve(rhs)
        t3 = time.perf_counter()
        if not np.all(np.isfinite(dv)):
            raise ConvergenceError(f"{where}: the solve produced NaN; {hint}")
        v1 = v0 + dv
        u1 = sys_.reduced(x0) + h * v1
        x1 = sys_.positions(u1, control.load_factor)
        jmin, at = sys_.min_jacobian(x1)
        if not jmin > 0:
            # SOFA would carry on with inverted elements; a single linearised step cannot
            # recover from them, so stop here with the reason.
            raise ConvergenceError(
                f"{where}: the step inverted an element (det F = {jmin:.3g} in {at}); {hint}"
            )
        vfull = (x1 - x0) / h
        return State(x1, vfull, state.time + h), StepStats(1, 0.0, 0.0, t1 - t0, t2 - t1, t3 - t2)
