"""Full finite-element plants: any compiled System (FemPlant) and the PMSQ arms (FemArmPlant).

Every step is one integrator step (ImplicitEuler by default) converged to tolerance; a failed
step raises ConvergenceError carrying its StepReport and leaves the plant's state unchanged.
"""

from __future__ import annotations

import numpy as np

from softquad.arm.scene import ArmScene
from softquad.integrators import ImplicitEuler, Static, StepReport
from softquad.model.observation import Observation
from softquad.model.state import Control, State
from softquad.plants.base import as_control
from softquad.plants.limit_point import LimitPointMonitor
from softquad.solvers.sensitivity import pressure_sensitivity
from softquad.system.system import System

__all__ = ["FemArmPlant", "FemPlant"]


class FemPlant:
    """A System advanced by an integrator. Tips are its probes (all, or those named)."""

    def __init__(
        self,
        system: System,
        integrator=None,
        initial_state: State | None = None,
        tips: tuple[str, ...] | None = None,
        tip_rotations: np.ndarray | None = None,
        tip_rest_positions_m: np.ndarray | None = None,
    ):
        self.system = system
        self.integrator = integrator or ImplicitEuler()
        names = system.probes.names
        tips = names if tips is None else tuple(tips)
        index = {n: i for i, n in enumerate(names)}
        self._tip_rows = np.array([index[n] for n in tips], dtype=np.int64)
        self.tip_names = tips
        k = len(tips)
        # Rotation of each tip's own frame (an arm frame) relative to the model frame.
        self._frames = np.broadcast_to(np.eye(3), (k, 3, 3)) if tip_rotations is None else tip_rotations
        rest = system.probes.rest_points[self._tip_rows]
        self._tip_rest = (
            np.einsum("kji,kj->ki", self._frames, rest)
            if tip_rest_positions_m is None
            else tip_rest_positions_m
        )
        self.initial_state = initial_state or system.rest_state()
        self.last_report: StepReport | None = None
        self._limit_points = LimitPointMonitor(system, self.exact_solver())
        self.reset()

    def exact_solver(self):
        """The float64 SPD solver of the system's pattern, for sensitivities and compliances,
        which need exact solves (the integrator's may factor in float32: NewtonOptions.
        factor_precision). The System caches solvers by backend and precision, so where the
        integrator factors in float64 this is its own solver."""
        return self.system.linear_solver(getattr(self.integrator, "linear_solver_name", None))

    # ------------------------------------------------------------------ protocol
    @property
    def n_inputs(self) -> int:
        return self.system.n_cavities

    @property
    def n_outputs(self) -> int:
        return Observation.size(len(self.tip_names), self.system.n_cavities)

    def reset(self, state: State | None = None, pressures=None) -> Observation:
        self.state = state or self.initial_state
        self.pressures = np.zeros(self.n_inputs) if pressures is None else np.asarray(pressures, float)
        self.last_report = None
        return self.observation

    def step(self, control, dt: float) -> Observation:
        control = as_control(control, self.n_inputs)
        new, report = self.integrator.step(self.system, self.state, control, dt)
        if not report.ok:
            report = self._limit_points.diagnose(report, self.state, self.pressures, control.cavity_pressures)
        self.last_report = report
        report.raise_for_status()
        self.state = new
        self.pressures = control.cavity_pressures.copy()
        return self.observation

    @property
    def observation(self) -> Observation:
        return self.observe(self.state, self.pressures)

    def save_state(self) -> dict:
        s = self.state
        return {
            "positions": s.positions.copy(),
            "velocities": s.velocities.copy(),
            "time": float(s.time),
            "pressures": self.pressures.copy(),
        }

    def restart_point(self) -> None:
        """A checkpoint of this plant was written: go on as a plant restored from it would, so
        that a run resumed from the checkpoint repeats the uninterrupted one bit for bit. The
        integrator forgets what it held from the last step (a factorisation held across steps,
        the acceleration predictor's history: integrators.implicit_euler), and a float32
        factorisation's fallback count starts again (solvers.mixed_precision)."""
        forget = getattr(self.integrator, "forget", None)
        if forget is not None:
            forget()
        solver = self.integrator.solver(self.system) if hasattr(self.integrator, "solver") else None
        reset = getattr(solver, "reset_fallbacks", None)
        if reset is not None:
            reset()

    def restore_state(self, saved: dict) -> None:
        self.state = State(
            np.array(saved["positions"], float), np.array(saved["velocities"], float), float(saved["time"])
        )
        self.pressures = np.array(saved["pressures"], float)
        self.last_report = None

    # ------------------------------------------------------------------ outputs
    def tip_displacements(self, state: State | None = None) -> np.ndarray:
        """(k, 3) tip displacements in each tip's own frame, m."""
        state = state or self.state
        u = self.system.probes.displacements(state.positions - self.system.rest_positions)[self._tip_rows]
        return np.einsum("kji,kj->ki", self._frames, u)

    def tip_rotations(self, state: State | None = None) -> np.ndarray:
        """(k, 3, 3) tip-frame rotations from rest, in each tip's own frame."""
        state = state or self.state
        R = self.system.probes.rotations(state.positions)[self._tip_rows]
        return np.einsum("kji,kjl,klm->kim", self._frames, R, self._frames)

    def observe(self, state: State, pressures) -> Observation:
        return Observation(
            state.time,
            self._tip_rest + self.tip_displacements(state),
            self._tip_rest,
            self.tip_rotations(state),
            self.system.cavity_volumes(state.positions),
            np.asarray(pressures, float),
        )

    def equilibrium(self, pressures=None, initial: State | None = None, load_steps: int = 1) -> State:
        """Static equilibrium under the given cavity pressures (Pa), ramped over load_steps;
        raises ConvergenceError when it fails. Does not change the plant's state."""
        p = np.zeros(self.n_inputs) if pressures is None else pressures
        static = Static(
            load_steps, newton=self.integrator.newton, linear_solver=self.integrator.linear_solver_name
        )
        state, report = static.step(self.system, initial or self.system.rest_state(), Control(p), 0.0)
        report.raise_for_status()
        return state


class FemArmPlant(FemPlant):
    """The PMSQ arm, or the quadrotor's four arms on their fixed frame (paper sec. II-C).

    Inputs: 4 cavity pressures per arm (arm 1's cavities 1-4, then arm 2's, ...), Pa.
    Tips: each arm's tip probe, in the arm's own frame (x along the arm, z up).
    """

    def __init__(
        self, scene: ArmScene, integrator=None, initial_state: State | None = None, linear_solver=None
    ):
        self.scene = scene
        system = System(scene.model)
        integrator = integrator or ImplicitEuler(linear_solver=linear_solver)
        frames = np.array([pl.rotation() for pl in scene.placements])
        rest = np.broadcast_to(np.asarray(scene.meshes.tip_point, float), (scene.n_arms, 3)).copy()
        super().__init__(system, integrator, initial_state, scene.tip_probes, frames, rest)

    @property
    def n_arms(self) -> int:
        return self.scene.n_arms

    @property
    def cavities_per_arm(self) -> int:
        return len(self.scene.cavity_names[0])

    def tiled(self, pressures) -> np.ndarray:
        """One arm's cavity pressures on every arm, (cavities_per_arm,) -> (n_inputs,); a full
        (n_inputs,) vector is returned as it is."""
        p = np.asarray(pressures, float).reshape(-1)
        return np.tile(p, self.n_arms) if p.size == self.cavities_per_arm else p

    def equilibrium(self, pressures=None, initial: State | None = None, load_steps: int = 1) -> State:
        """FemPlant.equilibrium; one arm's four pressures are applied to every arm."""
        return super().equilibrium(None if pressures is None else self.tiled(pressures), initial, load_steps)

    def cavity_volumes(self, state: State | None = None) -> np.ndarray:
        """(n_arms, cavities per arm) cavity volumes, m^3."""
        state = state or self.state
        return self.system.cavity_volumes(state.positions).reshape(self.n_arms, -1)

    def tip_pressure_sensitivity(self, state: State | None = None, pressures=None) -> np.ndarray | None:
        """(n_arms, 3, cavities per arm): d tip_i / d P of each arm's own cavities at a
        quasi-static state, arm frames, m/Pa (softquad.solvers.sensitivity); None past a limit
        point. Arms are independent (separate bodies), so an arm's tip depends on its own
        cavities only."""
        state = state or self.state
        p = self.pressures if pressures is None else self.tiled(pressures)
        S = pressure_sensitivity(self.system, state, Control(p), self.exact_solver())
        if S is None:
            return None
        P = self.system.probes
        per = self.cavities_per_arm
        J = np.zeros((self.n_arms, 3, per))
        for a, row in enumerate(self._tip_rows):
            Ja = np.einsum("n,cni->ic", P.weights[row], S[a * per : (a + 1) * per][:, P.nodes[row]])
            J[a] = self._frames[a].T @ Ja  # model frame -> arm frame
        return J
