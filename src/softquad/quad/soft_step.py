"""One control step of the vehicle with soft arms: the staggered step with the consistent impulse.

The algorithm is the one of softquad.quad.vehicle's module docstring (arms step under the
frozen rigid-frame motion, the hub integrates with the root wrench held, then the momentum
exchange of softquad.quad.coupling). This module computes it with the compiled kernels of
softquad.quad.vehicle_kernel instead of coupling's NumPy functions (the same formulas; those
stay the reference and the API): the per-step 3-vector and 3 x 3 arithmetic there cost more
in NumPy call overhead than the reduced arms' own step.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from softquad.quad import coupling
from softquad.quad import vehicle_kernel as vk
from softquad.quad.arms import ArmInertia, HubMotion
from softquad.quad.coupling import Pose
from softquad.quad.dynamics import P, Q, V, W
from softquad.quad.rotation import cross, quat_to_rotmat

if TYPE_CHECKING:
    from softquad.quad.vehicle import Quadrotor

__all__ = ["SoftStep"]


class SoftStep:
    """The soft step of one Quadrotor (its constant hub quantities computed once)."""

    def __init__(self, vehicle: Quadrotor):
        self.vehicle = vehicle
        rigid = vehicle.rigid
        self.m_h, self.c_h, self.J_h = float(rigid.mass), rigid.com.copy(), rigid.inertia.copy()
        self.K_hub = coupling.spatial_inertia(rigid)
        self.J_O = rigid.inertia_about(np.zeros(3))

    def warm_up(self) -> None:
        """Call every kernel of a step once at the current state (no side effects): loading
        numba's cached machine code costs a few hundred ms per process, a setup cost that
        would otherwise land in the first control step."""
        v = self.vehicle
        s = v.state
        R = quat_to_rotmat(s.quaternion)
        thrusts, torques = v.rotor_loads()
        arms = v.arms.inertia()
        rho = self.composite_com(R, s.position, arms)
        P0, L0 = self.momentum(R, s.position, s.velocity, s.angular_velocity, arms, rho)
        F0, M0 = self.rotor_wrench(R, s.position, thrusts, torques, rho)
        self._exchange_impulse(s.vector(), 1e-6, thrusts, torques, rho, P0, L0, F0, M0)
        self.arm_frame_motion(R, s.angular_velocity, thrusts, torques)
        v._integrate_hub(s.rotor_speeds, 1e-6, 1, np.zeros(3), np.zeros(3))
        warm = getattr(v.arms, "warm_up", None)
        if warm is not None:
            warm()

    # ------------------------------------------------------------------ pieces
    def momentum(self, R, position, velocity, w, arms: ArmInertia, about) -> tuple[np.ndarray, np.ndarray]:
        A, b = self.momentum_map(R, position, arms, about)
        y = A @ np.concatenate([velocity, w]) + b
        return y[:3], y[3:]

    def momentum_map(self, R, position, arms: ArmInertia, about):
        return vk.momentum_map(
            R, position, self.m_h, self.c_h, self.J_h, float(arms.mass), arms.first_moment,
            arms.second_moment, arms.linear_momentum, arms.angular_momentum, about,
        )  # fmt: skip

    def composite_com(self, R, position, arms: ArmInertia) -> np.ndarray:
        return vk.composite_com(R, position, self.m_h, self.c_h, float(arms.mass), arms.first_moment)

    def rotor_wrench(self, R, position, thrusts, torques, about) -> tuple[np.ndarray, np.ndarray]:
        arms = self.vehicle.arms
        pts, axes = arms.rotor_positions(), arms.rotor_axes()
        return vk.rotor_wrench_world(R, position, self.c_h, pts, axes, thrusts, torques, about)

    def arm_frame_motion(self, R, w, thrusts, torques) -> HubMotion:
        """Quadrotor.arm_frame_motion (coupling.rigid_frame_acceleration), compiled."""
        v = self.vehicle
        g_hub = R.T @ v.gravity
        inert = v.arms.inertia()
        A = vk.rigid_frame_acceleration(
            self.K_hub, self.m_h, self.c_h, self.J_O, float(inert.mass), inert.first_moment,
            inert.second_moment, inert.linear_momentum, inert.velocity_moment, w, v.arms.rotor_positions(),
            v.arms.rotor_axes(), thrusts, torques, g_hub,
        )  # fmt: skip
        return HubMotion(A[:3], w.copy(), A[3:], g_hub)

    # ------------------------------------------------------------------ the step
    def __call__(self, speed_cmd, dt, pressures, substeps) -> np.ndarray:
        v = self.vehicle
        s0 = v.state
        thrusts, torques = v.rotor_loads()
        R0 = quat_to_rotmat(s0.quaternion)
        arms0 = v.arms.inertia()
        rho = self.composite_com(R0, s0.position, arms0)  # fixed reference point of the step
        P0, L0 = self.momentum(R0, s0.position, s0.velocity, s0.angular_velocity, arms0, rho)
        F0, M0 = self.rotor_wrench(R0, s0.position, thrusts, torques, rho)
        motion = self.arm_frame_motion(R0, s0.angular_velocity, thrusts, torques)
        result = v.arms.step(motion, thrusts, torques, pressures, dt)
        v.root_force, v.root_torque = result.root_force_n, result.root_torque_nm
        v._model = None
        f, t = v._root_wrench_body()
        x = v._integrate_hub(speed_cmd, dt, substeps, f, t)
        if v.coupling == "momentum":
            x = self._exchange_impulse(x, dt, thrusts, torques, rho, P0, L0, F0, M0)
        return x

    def _exchange_impulse(self, x, dt, thrusts, torques, rho, P0, L0, F0, M0) -> np.ndarray:
        """Quadrotor's momentum-consistent end of a soft step (vehicle module docstring),
        compiled (vehicle_kernel.exchange_impulse; _exchange_impulse_reference in NumPy)."""
        v = self.vehicle
        arms1 = v.arms.inertia()
        return vk.exchange_impulse(
            x, float(dt), thrusts, torques, rho, P0, L0, F0, M0, float(v.total_mass), v.gravity, self.m_h,
            self.c_h, self.J_h, float(arms1.mass), arms1.first_moment, arms1.second_moment,
            arms1.linear_momentum, arms1.angular_momentum, v.arms.rotor_positions(), v.arms.rotor_axes(),
        )  # fmt: skip

    def _exchange_impulse_reference(self, x, dt, thrusts, torques, rho, P0, L0, F0, M0) -> np.ndarray:
        """_exchange_impulse in NumPy with softquad.quad.coupling (the vehicle's former code)."""
        v = self.vehicle
        R1 = quat_to_rotmat(x[Q])
        arms1 = v.arms.inertia()
        m = v.total_mass
        weight = m * v.gravity
        pts, axes = v.arms.rotor_positions(), v.arms.rotor_axes()
        F1, _ = coupling.rotor_wrench_world(Pose(x[P], R1), v.rigid.com, pts, axes, thrusts, torques, rho)
        P1 = P0 + dt * (weight + 0.5 * (F0 + F1))
        c_target = rho + 0.5 * dt * (P0 + P1) / m
        x[P] += c_target - coupling.composite_com(Pose(x[P], R1), v.rigid, arms1)
        pose1 = Pose(x[P], R1)
        _, M1 = coupling.rotor_wrench_world(pose1, v.rigid.com, pts, axes, thrusts, torques, rho)
        L1 = L0 + dt * (0.5 * (M0 + M1) + 0.5 * cross(c_target - rho, weight))
        x[V], x[W] = coupling.solve_hub_velocity(P1, L1, pose1, v.rigid, arms1, rho)
        return x
