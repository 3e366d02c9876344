"""Soft arms for the flying vehicle: the four PMSQ arms as finite elements in the hub frame.

``FemArms(params)`` builds the four-arm scene (softquad.arm.scene.build_arm_scene, n_arms = 4,
the vehicle's frame radius and arm geometry). The motor and propeller mass is a point mass on
each tip face (ArmGeometry.tip_mass_kg). The model's gravity is zero: the vehicle passes
gravity with the hub's motion. Each arm also carries:

* the rotor thrust T_i, a FollowerForceTerm on the spine's tip-face nodes. Its axis is the sum
  of the tip face's bottom-to-top corner lines (the motor's "up"). Equal nodal shares put the
  thrust at the face nodes' centroid, which is the rotor position reported to the mixer;
* the rotor drag torque Q_i = s_i k_Q Omega_i^2 about the same axis, a FollowerCoupleTerm
  (softquad.quad.follower_couple) on the same nodes;
* the hub's motion, as the loads of the hub frame: BodyForceTerm's M (g_model - a) with
  g_model = 0 and a = a_hub - R^T g (the hub origin's acceleration minus gravity, both in the
  hub frame: what an accelerometer at the hub origin reads, with its sign flipped), plus the
  Euler, centrifugal and Coriolis terms (softquad.physics.frame, via ArmSystem).

So Control.frame.linear_acceleration carries gravity. That choice keeps one Model for every
attitude; the alternative, a per-step model gravity, would need a new System each step.
Control.rotor_thrusts holds [T_1..T_4, Q_1..Q_4] (N, then N m).

FemArms advances the arms by one converged implicit Euler step per vehicle step, solved by
chord Newton with a reused factorisation (softquad.quad.chord; solver="newton" for the full
Newton of softquad.integrators, without the hub coupling below).

Hub coupling (couple_to_hub). The arms outweigh the hub: about z, J_arms = 3.8e-3 kg m^2
against J_hub = 5.1e-4 kg m^2. So the hub's reaction to the arms' own motion cannot lag by a
step. Feeding the arms the hub acceleration of the previous step is the added-mass
instability of partitioned schemes: a delayed feedback with gain J_arms / J_total = 0.88.
Measured, it diverged as dt shrank. The hub frame's acceleration over a step is therefore
split, with B(x) the nodal motion a + alpha x x of a frame acceleration A = (a, alpha) and K
the locked 6 x 6 inertia of the vehicle (softquad.quad.coupling.locked_inertia):
    A = A_ext - K^-1 B^T M x_rel''.
A_ext is the rigid-vehicle acceleration from the rotor loads, the velocity terms and gravity.
It is explicit, given as HubMotion. The second part, the reaction to the arms' relative
acceleration x_rel'' = (x1 - x0 - h v0) / h^2, is implicit. On the free unknowns it turns
the inertia into M - M B K^-1 B^T M, the exact Schur complement of the hub's six DOFs (a
symmetric rank-6 correction, ChordStepper's low-rank term). This is implicit Euler of arms
plus hub with the hub eliminated, monolithic in the hub's acceleration.
QuasiStaticArms solves the static equilibrium under the same loads every `update_every`
steps and moves the shape linearly from the previous solution to the latest one over the
following block: one block of lag, a continuous shape and a consistent relative velocity
for the momentum coupling. The vehicle starts both from ``settle`` (static equilibrium).
"""

from __future__ import annotations

import dataclasses
from typing import cast

import numpy as np

from softquad.arm.materials import ArmMaterials
from softquad.arm.scene import ArmScene, build_arm_scene
from softquad.errors import ConvergenceError, SceneError
from softquad.integrators import ImplicitEuler, Static, StepReport
from softquad.model.state import Control, FrameMotion, State
from softquad.physics.follower import FollowerForceTerm
from softquad.physics.term import Term
from softquad.plants.fem import FemPlant
from softquad.quad.arm_system import ArmSystem
from softquad.quad.arms import ArmInertia, ArmStepResult, HubMotion
from softquad.quad.chord import ChordStepper
from softquad.quad.coupling import locked_inertia
from softquad.quad.follower_couple import FollowerCoupleTerm
from softquad.quad.mass import MassProperties
from softquad.quad.params import VehicleParams
from softquad.quad.rotation import cross
from softquad.solvers.newton import NewtonOptions

__all__ = ["FemArms", "QuasiStaticArms", "frame_motion", "tip_axis_pairs", "tip_face_nodes"]


def frame_motion(motion: HubMotion) -> FrameMotion:
    """The Control.frame of a hub motion, gravity folded into the linear acceleration."""
    return FrameMotion(
        motion.linear_acceleration - motion.gravity, motion.angular_velocity, motion.angular_acceleration
    )


def tip_axis_pairs(points_arm: np.ndarray, nodes: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """(p, 2) (bottom, top) node pairs of a tip face: nodes at the lowest and highest z with
    the same y (arm frame). At rest every pair is vertical, so the summed axis is exactly +z."""
    p = points_arm[nodes]
    z_lo, z_hi = p[:, 2].min(), p[:, 2].max()
    bottom = nodes[np.abs(p[:, 2] - z_lo) < tol]
    top = nodes[np.abs(p[:, 2] - z_hi) < tol]
    pairs = []
    for a in bottom:
        same = top[np.abs(points_arm[top, 1] - points_arm[a, 1]) < tol]
        if len(same):
            pairs.append((a, same[0]))
    if not pairs:
        raise SceneError("the arm tip face has no vertical bottom-top node pair for the rotor axis")
    return np.array(pairs, dtype=np.int64)


def tip_face_nodes(model, probe, to_arm_frame=None) -> tuple[np.ndarray, np.ndarray]:
    """(nodes (k,), pairs (p, 2)) of a tip probe's face in the model's global node numbering:
    the face nodes the rotor loads act on, and their tip_axis_pairs for the rotor axis.
    to_arm_frame maps the body's points into the arm frame (default: they already are)."""
    offsets, off = {}, 0
    for b in model.bodies:
        offsets[b.name] = off
        off += b.mesh.n_nodes
    points = model.body(probe.body).mesh.points
    in_arm = points if to_arm_frame is None else to_arm_frame(points)
    local = np.asarray(probe.frame_nodes, dtype=np.int64)
    return local + offsets[probe.body], tip_axis_pairs(in_arm, local) + offsets[probe.body]


def _blend(a: Control, b: Control, s: float) -> Control:
    """The loads (1 - s) a + s b: pressures, rotor loads and the frame's motion."""
    fa, fb = a.frame or FrameMotion(), b.frame or FrameMotion()

    def mix(u, v):
        return (1.0 - s) * np.asarray(u) + s * np.asarray(v)

    frame = FrameMotion(
        mix(fa.linear_acceleration, fb.linear_acceleration),
        mix(fa.angular_velocity, fb.angular_velocity),
        mix(fa.angular_acceleration, fb.angular_acceleration),
    )
    return Control(mix(a.cavity_pressures, b.cavity_pressures), mix(a.rotor_thrusts, b.rotor_thrusts), frame)


class FemArms:
    """Four FEM arms in the hub frame, stepped by implicit Euler (see the module docstring)."""

    carries_rotor_loads = True

    def __init__(
        self,
        params: VehicleParams,
        level: str = "coarse",
        order: int = 1,
        newton: NewtonOptions | None = None,
        rayleigh_mass: float = 0.0,
        rayleigh_stiffness: float = 0.0,
        solver: str = "chord",
        materials: ArmMaterials | None = None,
    ):
        """`materials` overrides the vehicle's arm material preset (same densities expected: the
        vehicle's mass budget uses the preset's)."""
        layout, rotor = params.arms, params.rotor
        if layout.count != 4:
            raise SceneError(f"FEM arms: the PMSQ scene has 4 arms, the vehicle {layout.count}")
        if np.any(layout.motor_offset_m):
            raise SceneError(
                "FEM arms put the motor on the arm's tip face; set arms.motor_offset_m = [0, 0, 0] "
                "(or use rigid arms)"
            )
        geometry = dataclasses.replace(layout.geometry, tip_mass_kg=rotor.mass_kg)
        self.scene: ArmScene = build_arm_scene(
            geometry,
            level,
            layout.materials if materials is None else materials,
            n_arms=4,
            order=order,
            frame_radius_m=layout.frame_radius_m,
            gravity=np.zeros(3),
            rayleigh_mass=rayleigh_mass,
            rayleigh_stiffness=rayleigh_stiffness,
        )
        self.n_arms = 4
        self.level = level
        self.thrust_terms, self.couple_terms = self._rotor_terms()
        rotor_terms = cast("tuple[Term, ...]", (*self.thrust_terms, *self.couple_terms))
        self.system = ArmSystem(self.scene.model, rotor_terms)
        frames = np.array([pl.rotation() for pl in self.scene.placements])
        rest = np.broadcast_to(np.asarray(self.scene.meshes.tip_point, float), (4, 3)).copy()
        self.integrator: ChordStepper | ImplicitEuler
        if solver == "chord":
            stepper = ChordStepper(newton)
            self.integrator, self._solve_static = stepper, stepper.solve
        elif solver == "newton":
            self.integrator = ImplicitEuler(newton=newton)
            self._solve_static = Static(1, newton=self.integrator.newton).solve
        else:
            raise SceneError(f"FEM arms: unknown solver {solver!r}; use 'chord' (default) or 'newton'")
        self.plant = FemPlant(self.system, self.integrator, None, self.scene.tip_probes, frames, rest)
        self.last_report: StepReport | None = None
        self._last_control: Control | None = None  # the loads of the current shape
        self.hub: MassProperties | None = None  # set by couple_to_hub
        self.hub_acceleration = np.zeros(6)  # (a, alpha) of the hub frame over the last step

    def _rotor_terms(self) -> tuple[list[FollowerForceTerm], list[FollowerCoupleTerm]]:
        model = self.scene.model
        thrusts, couples = [], []
        for k, (probe, pl) in enumerate(zip(model.probes, self.scene.placements, strict=True)):
            origin = pl.apply(np.zeros((1, 3)))[0]
            nodes, pairs = tip_face_nodes(model, probe, lambda x, pl=pl, o=origin: pl.to_arm_frame(x - o))
            thrusts.append(FollowerForceTerm(f"arm{k + 1}_thrust", k, nodes, pairs))
            couples.append(FollowerCoupleTerm(f"arm{k + 1}_drag", self.n_arms + k, nodes, pairs))
        return thrusts, couples

    # ------------------------------------------------------------------ ArmSet
    @property
    def state(self) -> State:
        return self.plant.state

    def reset(self) -> None:
        self.plant.reset()
        self._last_control = None

    def rotor_positions(self) -> np.ndarray:
        x = self.state.positions
        return np.array([x[t.load_nodes].mean(axis=0) for t in self.thrust_terms])

    def rotor_axes(self) -> np.ndarray:
        x = self.state.positions
        return np.array([t.axis(x)[0] for t in self.thrust_terms])

    def lumped_mass(self) -> MassProperties:
        return MassProperties.zero()

    def mass_kg(self) -> float:
        return self.system.total_mass()

    def tip_displacements(self) -> np.ndarray:
        return self.plant.tip_displacements()

    def inertia(self) -> ArmInertia:
        return self.system.inertia(self.state)

    def control(self, motion: HubMotion, thrusts, torques, pressures) -> Control:
        p = np.asarray(pressures, dtype=float).reshape(-1)
        loads = np.concatenate([np.asarray(thrusts, float), np.asarray(torques, float)])
        return Control(p, loads, frame_motion(motion))

    def settle(
        self, motion: HubMotion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa
    ) -> ArmStepResult:
        control = self.control(motion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa)
        state = self._static(control)
        self.plant.state = state
        self.plant.pressures = control.cavity_pressures.copy()
        F, M = self.system.root_wrench(state, None, control, None)
        return ArmStepResult(F, M, self.tip_displacements())

    def _static(self, control: Control) -> State:
        """Static equilibrium under `control` from the current shape. If Newton fails in one
        go, the loads are ramped from the last ones applied in 4, 16, then 64 levels."""
        start = self.state
        previous = self._last_control or Control(
            np.zeros_like(control.cavity_pressures), np.zeros_like(control.rotor_thrusts), FrameMotion()
        )
        for levels in (1, 4, 16, 64):
            state, ok = start, True
            for k in range(1, levels + 1):
                new, report = self._solve_static(self.system, state, _blend(previous, control, k / levels))
                self.last_report = report
                if not report.ok:
                    ok = False
                    break
                state = new
            if ok:
                self._last_control = control
                return State(state.positions, np.zeros_like(state.positions), start.time, None)
        report.raise_for_status()
        raise AssertionError("unreachable")

    def couple_to_hub(self, hub: MassProperties | None) -> None:
        """Solve each step with the hub's six degrees of freedom implicit (module docstring,
        "Hub coupling"); `hub` is the rigid hub (hub frame). None: the motion given to step() is
        the whole frame motion (a hub of infinite inertia, e.g. a fixed frame)."""
        self.hub = hub

    def step(
        self, motion: HubMotion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa, dt
    ) -> ArmStepResult:
        control = self.control(motion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa)
        old = self.state
        low_rank = K = U = None
        if self.hub is not None and isinstance(self.integrator, ChordStepper):
            U = self.system.hub_coupling(old.positions)
            K = locked_inertia(self.hub, self.system.inertia(old))
            low_rank = (U, -np.linalg.inv(K) / dt**2)
            new, report = self.integrator.step(self.system, old, control, dt, low_rank=low_rank)
        else:
            new, report = self.integrator.step(self.system, old, control, dt)
        self.last_report = report
        report.raise_for_status()
        self.plant.state = new
        self.plant.pressures = control.cavity_pressures.copy()
        self._last_control = control
        F, M = self.system.root_wrench(new, old, control, dt)
        self.hub_acceleration = np.concatenate([motion.linear_acceleration, motion.angular_acceleration])
        if low_rank is not None and K is not None and U is not None:
            # The frame acceleration the arms' own motion adds, A_rel = -K^-1 U^T d / h^2: its
            # d'Alembert load -M B A_rel is part of what the roots pass to the hub.
            s = self.system
            d = s.reduced(new.positions) - s.reduced(old.positions) - dt * s.reduced_velocity(old.velocities)
            A_rel = -np.linalg.solve(K, U.T @ d) / dt**2
            g = (s.mass_full @ (s.rigid_modes(old.positions) @ A_rel)).reshape(-1, 3)
            F, M = F - g.sum(axis=0), M - cross(new.positions, g).sum(axis=0)
            self.hub_acceleration = self.hub_acceleration + A_rel
        return ArmStepResult(F, M, self.tip_displacements())

    # ------------------------------------------------------------------ state and output
    def save_state(self) -> dict:
        saved = self.plant.save_state()
        c = self._last_control
        if c is not None:
            f = c.frame or FrameMotion()
            saved.update(
                last_pressures=c.cavity_pressures.copy(),
                last_rotor_loads=c.rotor_thrusts.copy(),
                last_frame=np.concatenate(
                    [f.linear_acceleration, f.angular_velocity, f.angular_acceleration]
                ),
            )
        return saved

    def restore_state(self, saved: dict) -> None:
        self.plant.restore_state(saved)
        self._last_control = None
        if "last_frame" in saved:
            f = np.asarray(saved["last_frame"], float)
            frame = FrameMotion(f[:3], f[3:6], f[6:])
            self._last_control = Control(saved["last_pressures"], saved["last_rotor_loads"], frame)

    def mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(points (n, 3) m and rest points, hub frame; tets (k, nn) global; part (k,) = arm 1..4)."""
        tets, parts, off = [], [], 0
        for b in self.scene.model.bodies:
            tets.append(b.mesh.tets + off)
            arm = int(b.name.split("_")[0].removeprefix("arm"))
            parts.append(np.full(b.mesh.n_tets, arm))
            off += b.mesh.n_nodes
        return self.state.positions, self.system.rest_positions, np.vstack(tets), np.concatenate(parts)


class QuasiStaticArms(FemArms):
    """The arms in static equilibrium, re-solved every `update_every` vehicle steps (module
    docstring): no arm dynamics, the cheap option for slow morphing."""

    def __init__(self, params: VehicleParams, update_every: int = 1, **kw):
        if int(update_every) < 1:
            raise SceneError(f"QuasiStaticArms: update_every must be >= 1, got {update_every}")
        super().__init__(params, **kw)
        self.update_every = int(update_every)
        self._anchor()

    def _anchor(self) -> None:
        x = self.state.positions
        self._from, self._to = x.copy(), x.copy()
        self._since = 0
        self._block_s = 0.0

    def reset(self) -> None:
        super().reset()
        self._anchor()

    def settle(self, motion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa) -> ArmStepResult:
        out = super().settle(motion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa)
        self._anchor()
        return out

    def step(self, motion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa, dt) -> ArmStepResult:
        control = self.control(motion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa)
        t = self.state.time + dt
        if self._since == 0:  # a new block: solve where the arms should be, reach it over the block
            guess = 2.0 * self._to - self._from  # the last block's trend continued
            self.plant.state = State(guess, np.zeros_like(guess), self.state.time, None)
            try:
                target = self._static(control)
            except ConvergenceError:  # from the extrapolated shape; retry from the last solution
                self.plant.state = State(self._to.copy(), np.zeros_like(self._to), self.state.time, None)
                target = self._static(control)
            self._from, self._to = self._to, target.positions.copy()
            self._block_s = self.update_every * dt
        self._since += 1
        s = self._since / self.update_every
        x = self._from + s * (self._to - self._from)
        v = (self._to - self._from) / self._block_s
        self.plant.state = State(x, v, t, None)
        self.plant.pressures = control.cavity_pressures.copy()
        if self._since == self.update_every:
            self._since = 0
        F, M = self.system.root_wrench(self.plant.state, None, control, None)
        return ArmStepResult(F, M, self.tip_displacements())

    def save_state(self) -> dict:
        s = super().save_state()
        s.update(
            qs_from=self._from.copy(), qs_to=self._to.copy(), qs_since=self._since, qs_block=self._block_s
        )
        return s

    def restore_state(self, saved: dict) -> None:
        super().restore_state(saved)
        self._from = np.array(saved["qs_from"], float)
        self._to = np.array(saved["qs_to"], float)
        self._since = int(saved["qs_since"])
        self._block_s = float(saved["qs_block"])
