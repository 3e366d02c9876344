"""Closed-loop flight: geometric controller + mixer at the control rate, vehicle in between.

At each control instant t_k = k dt (dt = 1 / rate_hz) the controller reads the state, the mixer
turns [f, M] into rotor thrusts for the *current* rotor poses (morphing) or the nominal ones
(fixed), the thrusts become speed commands Omega_i = sqrt(T_i / k_T), and the vehicle integrates
to t_{k+1} with that command held (zero-order hold, as a flight controller's ESC output).
The controller's model is the vehicle with its arms rigid in the rest shape (total mass,
Quadrotor.control_inertia); the fixed mixer uses that shape's rotor poses, the morphing mixer
the current ones, measured from the vehicle's current centre of mass.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from softquad.quad.allocation import Allocation, make_mixer, wrench_matrix
from softquad.quad.geometric import ControlOutput, Reference, se3_control
from softquad.quad.rotation import rotation_angle
from softquad.quad.schedule import PressureSchedule
from softquad.quad.trajectory import Trajectory
from softquad.quad.vehicle import Quadrotor

__all__ = ["FlightLog", "FlightController", "fly"]


class FlightController:
    """Lee et al. (2010) controller and a mixer for one vehicle: state -> rotor-speed command."""

    def __init__(self, vehicle: Quadrotor, mixer: str = "morphing"):
        self.vehicle = vehicle
        p = vehicle.params
        k_t = p.rotor.thrust_coefficient
        self.mixer = make_mixer(
            mixer,
            vehicle.nominal_rotor_positions(),
            vehicle.nominal_rotor_axes(),
            vehicle.spin,
            p.rotor.torque_to_thrust_m,
            p.rotor.thrust_min_n,
            p.rotor.thrust_max_n,
            vehicle=vehicle,
        )
        self.k_t = k_t
        self.kappa = p.rotor.torque_to_thrust_m

    def delivered(self, thrusts_n: np.ndarray) -> np.ndarray:
        """(6,) body force (N) and moment (N m) the thrusts give at the *current* rotor poses:
        what the vehicle gets, whatever poses the mixer assumed."""
        v = self.vehicle
        return wrench_matrix(v.rotor_positions(), v.rotor_axes(), v.spin, self.kappa) @ thrusts_n

    def __call__(self, ref: Reference) -> tuple[np.ndarray, ControlOutput, Allocation]:
        v, s = self.vehicle, self.vehicle.state
        out = se3_control(
            s.position,
            s.velocity,
            s.rotation,
            s.angular_velocity,
            ref,
            v.total_mass,
            v.control_inertia,
            v.params.gravity_m_s2,
            v.params.control,
        )
        alloc = self.mixer(out.thrust_n, out.moment_nm, v.rotor_positions(), v.rotor_axes())
        return np.sqrt(alloc.thrusts_n / self.k_t), out, alloc


@dataclass
class FlightLog:
    """Everything recorded at each control instant (rows), SI units."""

    time_s: np.ndarray
    position_m: np.ndarray  # (N, 3)
    quaternion: np.ndarray  # (N, 4) [w, x, y, z]
    velocity_m_s: np.ndarray
    angular_velocity_rad_s: np.ndarray
    rotor_speeds_rad_s: np.ndarray  # (N, n) actual
    rotor_thrusts_n: np.ndarray  # (N, n) actual, k_T Omega^2
    speed_commands_rad_s: np.ndarray  # (N, n)
    reference_position_m: np.ndarray
    reference_yaw_rad: np.ndarray
    position_error_m: np.ndarray  # (N,) |x - x_d|
    attitude_error_deg: np.ndarray  # (N,) angle of R_d^T R
    saturated: np.ndarray  # (N,) bool
    lateral_force_n: np.ndarray  # (N,) |parasitic body x-y force| of the thrusts, current poses
    moment_error_nm: np.ndarray  # (N,) |delivered - commanded moment|, current poses
    allocation_residual: np.ndarray  # (N,) |A T - [f, M]|
    tip_displacements_m: np.ndarray  # (N, n_arms, 3)
    cavity_pressures_pa: np.ndarray  # (N, n_arms, 4)
    rotor_positions_m: np.ndarray  # (N, n, 3) body axes, from the vehicle's current com
    rotor_axes: np.ndarray  # (N, n, 3) unit thrust axes, body axes
    mixer: str = "morphing"


def fly(
    vehicle: Quadrotor,
    trajectory: Trajectory,
    duration_s: float,
    mixer: str = "morphing",
    pressures: PressureSchedule | None = None,
    callback: Callable[[int, float, np.ndarray], None] | None = None,
) -> FlightLog:
    """Fly `trajectory` for `duration_s` from the vehicle's current state; one row per control step.
    callback(k, t, pressures) runs after row k is logged (output, progress)."""
    ctrl = FlightController(vehicle, mixer)
    params = vehicle.params.control
    dt, substeps = params.dt, params.physics_substeps
    n_steps = int(round(duration_s / dt))
    schedule = pressures or PressureSchedule()
    rows: dict[str, list] = {k: [] for k in FlightLog.__dataclass_fields__ if k != "mixer"}
    t0 = vehicle.state.time
    for k in range(n_steps + 1):
        t = t0 + k * dt
        ref = trajectory(t)
        cmd, out, alloc = ctrl(ref)
        p = schedule(t)
        s = vehicle.state
        rows["time_s"].append(t)
        rows["position_m"].append(s.position)
        rows["quaternion"].append(s.quaternion)
        rows["velocity_m_s"].append(s.velocity)
        rows["angular_velocity_rad_s"].append(s.angular_velocity)
        rows["rotor_speeds_rad_s"].append(s.rotor_speeds)
        rows["rotor_thrusts_n"].append(vehicle.rotor_thrusts())
        rows["speed_commands_rad_s"].append(cmd)
        rows["reference_position_m"].append(ref.position)
        rows["reference_yaw_rad"].append(ref.yaw)
        rows["position_error_m"].append(float(np.linalg.norm(out.position_error_m)))
        rows["attitude_error_deg"].append(np.degrees(rotation_angle(out.desired_rotation, s.rotation)))
        rows["saturated"].append(alloc.saturated)
        # The morphing mixer's wrench is already that of the current poses (the same matrix).
        delivered = alloc.wrench if ctrl.mixer.name == "morphing" else ctrl.delivered(alloc.thrusts_n)
        rows["lateral_force_n"].append(float(np.linalg.norm(delivered[:2])))
        rows["moment_error_nm"].append(float(np.linalg.norm(delivered[3:] - out.moment_nm)))
        rows["allocation_residual"].append(float(np.linalg.norm(alloc.residual)))
        rows["tip_displacements_m"].append(vehicle.arms.tip_displacements())
        rows["cavity_pressures_pa"].append(p)
        rows["rotor_positions_m"].append(vehicle.rotor_positions())
        rows["rotor_axes"].append(vehicle.rotor_axes())
        if callback is not None:
            callback(k, t, p)
        if k < n_steps:
            vehicle.step(cmd, dt, p, substeps)
    arrays = {k: np.asarray(v) for k, v in rows.items()}
    return FlightLog(**arrays, mixer=ctrl.mixer.name)
