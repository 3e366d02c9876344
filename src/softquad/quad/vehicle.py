"""The flying vehicle: hub components + an ArmSet + rotors, stepped with softquad.quad.dynamics.

``Quadrotor(params, arms)`` assembles the rigid body (hub boxes plus the arms' lumped mass),
puts the body frame at its centre of mass and steps it.

Rigid arms (stage A): all arm mass is in the rigid body and the rotor loads act on it
directly. Each step integrates the rigid body over dt in ``physics_substeps`` RK4 steps with
the rotor-speed command held.

Soft arms (``arms.carries_rotor_loads``): staggered coupling with a consistent impulse
(softquad.quad.coupling). Each step:

1. the arms step in the hub frame (FemArms: implicit Euler). They take the motion the vehicle
   would have as one rigid body in its current shape (arm_frame_motion), frozen over the step,
   plus the hub's reaction to the arms' own acceleration, implicitly (the hub's six DOFs
   eliminated into the arms' Newton system, softquad.quad.fem_arms). They also carry the rotor
   thrusts and drag torques at the start-of-step rotor speeds, as follower loads on the
   deformed tips;
2. the rigid hub integrates over dt (RK4) with the arms' root wrench held;
3. ``coupling="momentum"`` (default): the hub's velocity is then set so that the total momentum
   (hub + arm nodes, linear and angular about the composite com) has changed by exactly the
   external impulse. That impulse is gravity exactly plus the rotor loads by the trapezoidal
   rule. The vehicle is also translated so that its com has moved by dt (P_k + P_k+1) / (2 m).
   The hub thus takes the reaction impulse the arms actually exerted, and a free-floating
   vehicle conserves momentum to round-off. ``coupling="staggered"`` skips this step and keeps
   the plain first-order splitting.

The soft step's hub quantities (momenta, rotor wrench, rigid-frame acceleration, RK4, the
exchange) are computed by compiled kernels (softquad.quad.soft_step, vehicle_kernel) with the
formulas of softquad.quad.coupling and softquad.quad.dynamics, which stay the reference.

The controller sees the vehicle as a rigid body with the nominal (rest-shape) mass properties:
``control_inertia`` and ``nominal_rotor_positions`` (the fixed mixer). ``rotor_positions``
gives the current rotor points, measured from the current centre of mass of hub plus arms,
and the morphing mixer uses them.
"""

from __future__ import annotations

import numpy as np

from softquad.errors import SceneError
from softquad.quad.allocation import allocation_matrix
from softquad.quad.arms import ArmSet, HubMotion, RigidArms, nominal_rotor_positions
from softquad.quad.coupling import (
    Pose,
    composite_com,
    rigid_frame_acceleration,
    total_momentum,
)
from softquad.quad.dynamics import (
    HubState,
    RigidBodyModel,
    rotor_wrench,
    state_derivative,
)
from softquad.quad.hover_trim import HoverTrimProblem, TrimResult, solve_hover_trim
from softquad.quad.mass import MassProperties, box, combine
from softquad.quad.params import VehicleParams
from softquad.quad.rotation import cross, quat_from_rotvec, quat_to_rotmat
from softquad.quad.soft_step import SoftStep
from softquad.quad.vehicle_kernel import rk4_step as rk4_kernel

__all__ = ["Quadrotor", "hub_mass"]

_NO_MOTION = HubMotion()  # rigid arms do not need the hub motion
COUPLINGS = ("momentum", "staggered")


def hub_mass(params: VehicleParams) -> MassProperties:
    """The hub components (boxes) as one rigid body, hub frame."""
    return combine(box(c.mass_kg, c.size_m, c.centre_m) for c in params.hub_components)


class Quadrotor:
    """A rigid hub carrying `arms` (RigidArms by default); SI units, see the module docstring."""

    def __init__(
        self,
        params: VehicleParams,
        arms: ArmSet | None = None,
        coupling: str = "momentum",
        pressures: np.ndarray | None = None,
    ):
        """`pressures` (n_arms, 4) Pa: the cavity pressures of the initial hover trim (soft arms)."""
        self.params = params
        self.arms: ArmSet = arms if arms is not None else RigidArms.from_params(params)
        if self.arms.n_arms != params.arms.count:
            raise SceneError(f"the arm set has {self.arms.n_arms} arms, the vehicle {params.arms.count}")
        if coupling not in COUPLINGS:
            raise SceneError(f"unknown coupling {coupling!r}; use one of {COUPLINGS}")
        self.coupling = coupling
        self.hub = hub_mass(params)
        self.rigid = combine([self.hub, self.arms.lumped_mass()])
        # The design mass properties: every arm rigid in its rest shape (what RigidArms lumps).
        self.nominal = combine([self.hub, RigidArms.from_params(params).lumped_mass()])
        total = self.total_mass
        tol = params.total_mass_tolerance
        if abs(total - params.paper_total_mass_kg) > tol * params.paper_total_mass_kg:
            raise SceneError(
                f"{params.source}: the parts weigh {total:.4f} kg, not {params.paper_total_mass_kg:g} kg "
                f"within {100 * tol:g} %; correct the component masses or paper_total_mass_kg"
            )
        self.spin = params.arms.spin_directions.copy()
        self.gravity = np.array([0.0, 0.0, -params.gravity_m_s2])
        self._model: RigidBodyModel | None = None
        self.root_force = np.zeros(3)  # last arm root wrench on the hub (hub frame, about its origin)
        self.root_torque = np.zeros(3)
        self._settled: tuple | None = None  # (key, saved arm state, root wrench) of the last settle
        self.last_trim: TrimResult | None = None  # the soft arms' last hover trim (hover_speeds)
        if hasattr(self.arms, "couple_to_hub"):
            self.arms.couple_to_hub(self.rigid)  # the hub's DOFs implicit in the arms' step
        self._soft_step = SoftStep(self)
        self._soft_model = self.model()  # soft arms: what the hub's RK4 needs (poses unused)
        self.state = self.hover_state(np.zeros(3), pressures=pressures)
        # Load the compiled kernels of a step now, not in the first control step (SoftStep.warm_up).
        if self.soft:
            self._soft_step.warm_up()
        else:
            self._integrate_hub(self.state.rotor_speeds, 1e-6, 1, None, None)

    # ------------------------------------------------------------------ mass and geometry
    @property
    def soft(self) -> bool:
        return bool(self.arms.carries_rotor_loads)

    @property
    def mass(self) -> float:
        """Mass of the rigid body (kg) the Newton-Euler equations move."""
        return self.rigid.mass

    @property
    def total_mass(self) -> float:
        """Hub plus all arm mass, lumped or not (kg); the weight the rotors carry."""
        return self.hub.mass + self.arms.mass_kg()

    @property
    def inertia(self) -> np.ndarray:
        return self.rigid.inertia

    @property
    def control_inertia(self) -> np.ndarray:
        """Inertia (kg m^2) the controller assumes: the whole vehicle, arms at rest."""
        return self.nominal.inertia

    @property
    def com_hub(self) -> np.ndarray:
        """Centre of mass of the rigid body in the hub frame (m): the body-frame origin."""
        return self.rigid.com

    def composite_com_hub(self) -> np.ndarray:
        """Centre of mass of hub plus arms, current shape, hub frame (m)."""
        arm = self.arms.inertia()
        return (self.rigid.mass * self.rigid.com + arm.first_moment) / (self.rigid.mass + arm.mass)

    def rotor_positions(self) -> np.ndarray:
        """(n, 3) m: current rotor points from the current centre of mass of the vehicle."""
        return self.arms.rotor_positions() - self.composite_com_hub()

    def rotor_axes(self) -> np.ndarray:
        return self.arms.rotor_axes()

    def nominal_rotor_positions(self) -> np.ndarray:
        """(n, 3) m: rotor points of the rest shape from the nominal centre of mass."""
        return nominal_rotor_positions(self.params.arms) - self.nominal.com

    def nominal_rotor_axes(self) -> np.ndarray:
        return np.tile([0.0, 0.0, 1.0], (self.params.arms.count, 1))

    def model(self) -> RigidBodyModel:
        """The equations' parameters for the current rotor poses (cached while they do not change)."""
        positions, axes = self.arms.rotor_positions() - self.com_hub, self.rotor_axes()
        cached = self._model
        if (
            cached is not None
            and np.array_equal(cached.rotor_positions, positions)
            and np.array_equal(cached.rotor_axes, axes)
        ):
            return cached
        r = self.params.rotor
        self._model = RigidBodyModel(
            mass=self.mass,
            inertia=self.inertia,
            gravity=self.gravity,
            rotor_positions=positions,
            rotor_axes=axes,
            spin_directions=self.spin,
            thrust_coefficient=r.thrust_coefficient,
            torque_coefficient=r.torque_coefficient,
            time_constant_s=r.time_constant_s,
            speed_min_rad_s=r.speed_min_rad_s,
            speed_max_rad_s=r.speed_max_rad_s,
            apply_rotor_loads=not self.soft,
        )
        return self._model

    # ------------------------------------------------------------------ states
    def _allocate_hover(self) -> np.ndarray:
        """Rotor speeds whose thrust balances the weight with zero moment, current poses."""
        k = self.params.rotor.torque_to_thrust_m
        A = allocation_matrix(self.rotor_positions(), self.rotor_axes(), self.spin, k)
        weight = np.array([self.total_mass * self.params.gravity_m_s2, 0.0, 0.0, 0.0])
        thrusts = np.linalg.lstsq(A, weight, rcond=None)[0]
        return np.sqrt(np.clip(thrusts, 0.0, None) / self.params.rotor.thrust_coefficient)

    def hover_speeds(self, pressures: np.ndarray | None = None, tol: float = 1e-10) -> np.ndarray:
        """Rotor speeds (rad/s) of the hover trim. Soft arms: the thrusts whose wrench, for the
        poses of the arms deformed by them, is the weight with zero moment, by Newton's method
        on the thrusts (softquad.quad.hover_trim; leaves the arms settled there)."""
        speeds = self._allocate_hover()
        if not self.soft:
            return speeds
        problem = HoverTrimProblem(self, pressures)
        trim = solve_hover_trim(problem, problem.thrust_coefficient * speeds**2, tol)
        self.last_trim = trim
        speeds = problem.speeds(trim.thrusts)
        if self._settled is not None:
            # At the trim the free vehicle does not accelerate, so the held hub's loads are the free
            # hover's: a settle of the free hover at these speeds is this shape.
            p = np.zeros((self.arms.n_arms, 4)) if pressures is None else np.asarray(pressures, float)
            hover = HubState(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(3), np.zeros(3), speeds)
            self._settled = (self._settle_key(hover, p, False), *self._settled[1:])
        return speeds

    def hover_state(
        self, position: np.ndarray, yaw: float = 0.0, pressures: np.ndarray | None = None
    ) -> HubState:
        q = quat_from_rotvec(np.array([0.0, 0.0, yaw]))
        speeds = self.hover_speeds(pressures)
        return HubState(np.asarray(position, float), q, np.zeros(3), np.zeros(3), speeds, 0.0)

    def reset(self, state: HubState | None = None, pressures: np.ndarray | None = None) -> HubState:
        """Back to `state` (default: hover at the origin); soft arms settle under its loads."""
        state = state if state is not None else self.hover_state(np.zeros(3), pressures=pressures)
        self.arms.reset()
        self._model = None
        self.state = state
        if self.soft:
            self.settle(state, pressures)
        return self.state

    def settle(self, state: HubState, pressures: np.ndarray | None = None, held: bool = False) -> None:
        """Soft arms in static equilibrium for `state`: its rotor loads, gravity R^T g, its angular
        velocity, and the acceleration of the whole vehicle as one rigid body (arm_frame_motion).
        held: the hub held at rest instead (gravity only), as in the hover trim, where the loads
        must be a function of the thrusts alone; at the trim both are the same loads."""
        p = np.zeros((self.arms.n_arms, 4)) if pressures is None else np.asarray(pressures, float)
        thrusts, torques = self.rotor_loads(state)
        g_hub = quat_to_rotmat(state.quaternion).T @ self.gravity
        key = self._settle_key(state, p, held)
        if self._settled is not None and self._settled[0] == key and hasattr(self.arms, "restore_state"):
            self.arms.restore_state(self._settled[1])
            self.root_force, self.root_torque = self._settled[2]
            return
        motion = HubMotion(gravity=g_hub) if held else self.arm_frame_motion(state)
        result = self.arms.settle(motion, thrusts, torques, p)
        self.root_force, self.root_torque = result.root_force_n, result.root_torque_nm
        if hasattr(self.arms, "save_state"):
            self._settled = (key, self.arms.save_state(), (self.root_force, self.root_torque))
        self._model = None

    def _settle_key(self, state: HubState, pressures: np.ndarray, held: bool) -> tuple:
        """What a settled shape depends on: gravity in the hub frame, w, thrusts, pressures."""
        g_hub = quat_to_rotmat(state.quaternion).T @ self.gravity
        thrusts = self.rotor_loads(state)[0]
        return (
            held,
            *np.round(np.concatenate([g_hub, state.angular_velocity, thrusts, pressures.ravel()]), 12),
        )

    def rotor_thrusts(self, state: HubState | None = None) -> np.ndarray:
        s = self.state if state is None else state
        return self.params.rotor.thrust_coefficient * s.rotor_speeds**2

    def rotor_loads(self, state: HubState | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Thrusts (N) and signed drag torques about +n_i (N m) at the state's rotor speeds."""
        s = self.state if state is None else state
        w2 = s.rotor_speeds**2
        r = self.params.rotor
        return r.thrust_coefficient * w2, self.spin * r.torque_coefficient * w2

    def _root_wrench_body(self) -> tuple[np.ndarray, np.ndarray]:
        """The last root wrench as body force and torque about the rigid body's com."""
        return self.root_force, self.root_torque - cross(self.com_hub, self.root_force)

    def hub_motion(self, speed_cmd: np.ndarray) -> HubMotion:
        """Motion of the hub-frame origin at the current state (hub frame), for the arms."""
        model = self.model()
        x = self.state.vector()
        cmd = np.clip(speed_cmd, model.speed_min_rad_s, model.speed_max_rad_s)
        f, t = self._root_wrench_body()
        dx = state_derivative(x, cmd, model, f, t)
        R = self.state.rotation
        w, alpha = x[10:13], dx[10:13]
        d = -self.com_hub  # com -> hub origin
        a = R.T @ dx[3:6] + cross(alpha, d) + cross(w, cross(w, d))
        return HubMotion(a, w.copy(), alpha.copy(), R.T @ self.gravity)

    def arm_frame_motion(self, state: HubState | None = None) -> HubMotion:
        """The hub motion given to the soft arms for a step from `state` (default: the current
        one): A_ext, the acceleration the vehicle would have as one rigid body in its current
        shape (softquad.quad.coupling.rigid_frame_acceleration), with w and gravity R^T g.
        FemArms adds the hub's reaction to the arms' own motion implicitly (couple_to_hub)."""
        s = self.state if state is None else state
        R = quat_to_rotmat(s.quaternion)
        g_hub = R.T @ self.gravity
        thrusts, torques = self.rotor_loads(s)
        A = rigid_frame_acceleration(
            self.rigid,
            self.arms.inertia(),
            s.angular_velocity,
            self.arms.rotor_positions(),
            self.arms.rotor_axes(),
            thrusts,
            torques,
            g_hub,
        )
        return HubMotion(A[:3], s.angular_velocity.copy(), A[3:], g_hub)

    # ------------------------------------------------------------------ stepping
    def step(
        self,
        speed_cmd: np.ndarray,
        dt: float,
        cavity_pressures_pa: np.ndarray | None = None,
        substeps: int = 1,
    ) -> HubState:
        """Advance by dt with the rotor-speed command (rad/s) held; returns the new state."""
        if dt <= 0 or not np.isfinite(dt):
            raise SceneError(f"step: dt must be a positive time in s, got {dt}")
        speed_cmd = np.asarray(speed_cmd, dtype=float)
        pressures = np.zeros((self.arms.n_arms, 4)) if cavity_pressures_pa is None else cavity_pressures_pa
        if not self.soft:
            zeros = np.zeros(self.arms.n_arms)
            self.arms.step(_NO_MOTION, zeros, zeros, pressures, dt)
            x = self._integrate_hub(speed_cmd, dt, substeps, None, None)
        else:
            x = self._step_soft(speed_cmd, dt, pressures, substeps)
        self.state = HubState.from_vector(x, self.state.time + dt)
        return self.state

    def _integrate_hub(self, speed_cmd, dt, substeps, extra_f, extra_t) -> np.ndarray:
        """`substeps` RK4 steps (dynamics.rk4_step, compiled: vehicle_kernel.rk4_step). Soft
        arms: the rotor loads are in the root wrench, so the rotor poses do not enter."""
        model = self.model() if not self.soft else self._soft_model
        x = self.state.vector()
        cmd = np.clip(speed_cmd, model.speed_min_rad_s, model.speed_max_rad_s)
        zero = np.zeros(3)
        f = zero if extra_f is None else np.asarray(extra_f, float)
        t = zero if extra_t is None else np.asarray(extra_t, float)
        x, ok = rk4_kernel(
            x, cmd, dt / substeps, int(substeps), model.mass, model.inertia, model.inertia_inv,
            model.gravity, model.wrench_per_thrust, model.thrust_coefficient, model.apply_rotor_loads,
            model.time_constant_s, f, t,
        )  # fmt: skip
        if not ok:
            raise FloatingPointError(f"rigid-body step produced non-finite values (dt = {dt / substeps} s)")
        x[13:] = np.clip(x[13:], model.speed_min_rad_s, model.speed_max_rad_s)
        return x

    def _step_soft(self, speed_cmd, dt, pressures, substeps) -> np.ndarray:
        """The soft step of the module docstring (softquad.quad.soft_step, compiled pieces)."""
        return self._soft_step(speed_cmd, dt, pressures, substeps)

    def momentum(self, about: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Total linear momentum (kg m/s) and angular momentum (kg m^2/s) about `about` (world;
        default the composite com), hub plus arms."""
        s = self.state
        pose = Pose(s.position, s.rotation)
        arms = self.arms.inertia()
        point = composite_com(pose, self.rigid, arms) if about is None else np.asarray(about, float)
        return total_momentum(pose, s.velocity, s.angular_velocity, self.rigid, arms, point)

    def wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """Rotor force and torque (body frame, about the com) at the current rotor speeds."""
        return rotor_wrench(self.state.rotor_speeds, self.model())
