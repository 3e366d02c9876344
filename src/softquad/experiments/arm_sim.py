"""The simulated PMSQ arm(s) used by the experiments: scene, solver, tip observation, output."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softquad.arm.scene import ArmScene, build_arm_scene
from softquad.control.protocol import Observation
from softquad.experiments.config import ExperimentConfig
from softquad.model.state import Control, State
from softquad.solvers.integrators import Simulator, StepStats
from softquad.solvers.sensitivity import pressure_sensitivity


@dataclass(frozen=True)
class OutputMesh:
    tets: np.ndarray  # (m, nn) global nodes of all bodies
    regions: np.ndarray  # (m,) 1 actuator, 2 spine
    cavity_nodes: tuple[np.ndarray, ...]  # global wall nodes of each cavity


class ArmSimulation:
    """One arm (or the four arms of the quadrotor, all driven with the same pressures)."""

    def __init__(self, config: ExperimentConfig):
        self.config = config
        self.scene: ArmScene = build_arm_scene(
            level=config.level,
            materials=config.materials,
            n_arms=config.n_arms,
            conforming=config.conforming,
            order=config.order,
            rayleigh_mass=config.rayleigh_mass,
            rayleigh_stiffness=config.rayleigh_stiffness,
        )
        self.sim = Simulator(self.scene.model, linear_solver=config.linear_solver)
        self.system = self.sim.system
        probe_index = {n: i for i, n in enumerate(self.system.probes.names)}
        self._tip_rows = [probe_index[n] for n in self.scene.tip_probes]
        self.tip_rest_arm_frame = np.asarray(self.scene.meshes.tip_point, float)
        self.output_mesh = self._output_mesh()

    # ------------------------------------------------------------------ observation
    def tip_displacements(self, state: State) -> np.ndarray:
        """(n_arms, 3) tip displacement of each arm in its own frame (m)."""
        u = self.system.probes.displacements(state.positions - self.system.rest_positions)
        u = u[self._tip_rows]
        return np.array([pl.to_arm_frame(d) for pl, d in zip(self.scene.placements, u, strict=True)])

    def observation(self, state: State, pressures: np.ndarray | None = None) -> Observation:
        d = self.tip_displacements(state)[0]
        return Observation(
            time_s=state.time,
            tip_position_m=self.tip_rest_arm_frame + d,
            tip_rest_position_m=self.tip_rest_arm_frame,
            cavity_pressures_pa=pressures,
        )

    def cavity_volumes(self, state: State) -> np.ndarray:
        """(n_arms, 4) cavity volumes (m^3)."""
        return self.system.cavity_volumes(state.positions).reshape(self.scene.n_arms, 4)

    # ------------------------------------------------------------------ physics
    def control(self, pressures4: np.ndarray) -> Control:
        """The same four cavity pressures (Pa) on every arm."""
        return Control(np.tile(np.asarray(pressures4, float), self.scene.n_arms))

    def equilibrium(self, pressures4, initial: State | None = None, load_steps: int = 1) -> State:
        state, _ = self.sim.static(self.control(pressures4), load_steps=load_steps, initial=initial)
        return state

    def step(self, state: State, pressures4, dt: float) -> tuple[State, StepStats]:
        return self.sim.step(state, self.control(pressures4), dt, "implicit_euler")

    def tip_pressure_sensitivity(self, state: State, pressures4) -> np.ndarray | None:
        """d(tip of arm 1, arm frame)/d(P1..P4) at a quasi-static state: (3, 4) in m/Pa.

        The same pressures drive every arm, and arms are independent, so arm 1's tip depends on
        its own four cavities only. None past a limit point (static Hessian not definite).
        """
        S = pressure_sensitivity(self.sim, state, self.control(pressures4))
        if S is None:
            return None
        P = self.system.probes
        row = self._tip_rows[0]
        J = np.einsum("n,cni->ic", P.weights[row], S[:4][:, P.nodes[row]])
        return self.scene.placements[0].to_arm_frame(J.T).T

    # ------------------------------------------------------------------ output
    def _output_mesh(self) -> OutputMesh:
        tets, regions = [], []
        for b in self.system.blocks:
            tets.append(b.kinematics.nodes)
            rid = 2 if "spine" in b.name else 1
            regions.append(np.full(len(b.kinematics.nodes), rid))
        cav = tuple(np.unique(c.triangles) for c in self.system.cavities)
        return OutputMesh(np.vstack(tets), np.concatenate(regions), cav)

    def write_vtu(self, writer, state: State, pressures4) -> None:
        p_all = np.tile(np.asarray(pressures4, float), self.scene.n_arms)
        wall_pressure = np.zeros(self.system.n_nodes)
        for nodes, p in zip(self.output_mesh.cavity_nodes, p_all, strict=True):
            wall_pressure[nodes] = p
        writer.write(
            state.time,
            state.positions,
            self.output_mesh.tets,
            point_data={
                "displacement_m": state.positions - self.system.rest_positions,
                "cavity_wall_pressure_pa": wall_pressure,
            },
            cell_data={"region": self.output_mesh.regions},
            field_data={"cavity_pressures_pa": p_all, "time_s": state.time},
        )
