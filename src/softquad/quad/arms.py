"""The arms seen from the hub: the ArmSet protocol, and RigidArms (the arms as rigid beams).

Frames. The *hub frame* has its origin at the frame-plate centre, x along arm 1, z up; arm k
(k = 0..3) is rooted at ``frame_radius (cos yaw_k, sin yaw_k, 0)`` with ``yaw_k = k pi/2`` and has
its own *arm frame* (x along the arm, z up), exactly as softquad.arm.scene.quad_placements. The
vehicle integrates the rigid body about its centre of mass; it converts hub-frame quantities
itself (softquad.quad.vehicle).

An ArmSet tells the vehicle, after each step, where the rotors are and where they point
(deformed), what wrench the arm roots put on the hub, and how much mass moves rigidly with the
hub. Two kinds of implementation:

* rigid arms (RigidArms here): all arm and motor mass is lumped into the hub's rigid body,
  the rotor poses are the nominal ones, and the vehicle applies rotor thrust and drag torque to
  the rigid body directly (``carries_rotor_loads = False``); the root wrench is zero.
* soft arms (FemArms, QuasiStaticArms in softquad.quad.fem_arms; a reduced arm can follow
  the same protocol): the arms keep their own mass (``lumped_mass`` covers only what is rigid,
  ``inertia`` the rest: its distribution and relative momentum in the hub frame), the vehicle
  hands the rotor thrusts and torques to ``step`` as follower loads on the deformed tips
  (``carries_rotor_loads = True``), and the root reaction wrench that comes back drives the hub
  (softquad.quad.vehicle, softquad.quad.coupling).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from softquad.arm.geometry import CAVITY_IDS, ArmGeometry
from softquad.arm.materials import arm_materials
from softquad.quad.mass import MassProperties, box_with_holes, combine, point_mass
from softquad.quad.params import ArmLayout, RotorParams, VehicleParams
from softquad.quad.rotation import cross

__all__ = [
    "ArmInertia",
    "HubMotion",
    "ArmStepResult",
    "ArmSet",
    "RigidArms",
    "arm_yaws",
    "arm_root_positions",
    "arm_rotation",
    "arm_body_mass",
    "nominal_rotor_positions",
]


@dataclass(frozen=True)
class HubMotion:
    """Motion of the hub frame in an inertial frame, expressed in the hub frame.

    Same fields as softquad.model.state.FrameMotion (linear acceleration of the hub-frame origin
    m/s^2, angular velocity rad/s, angular acceleration rad/s^2), plus gravity in the hub frame
    (m/s^2), so that an arm feels ``m (g_hub - a) - m alpha x r - m w x (w x r) - 2 m w x v``.
    """

    linear_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gravity: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass(frozen=True)
class ArmStepResult:
    """What one arm step returns, hub frame: root force (N) and torque about the hub origin (N m)
    that the arms exert on the hub, and tip displacements (m) from the rest pose, per arm."""

    root_force_n: np.ndarray
    root_torque_nm: np.ndarray
    tip_displacements_m: np.ndarray


@dataclass(frozen=True)
class ArmInertia:
    """Mass distribution and relative momentum of the arms' non-lumped mass, hub frame, SI.

    mass (kg); first_moment s = sum m_i x_i (kg m); second_moment G = sum m_ij x_i x_j^T (kg m^2,
    so that the inertia about the hub origin is tr(G) I - G); linear_momentum q = sum m_i v_i
    (kg m/s) and angular_momentum h = sum m_ij x_i x v_j about the hub origin (kg m^2/s), with
    the velocities v relative to the hub frame; velocity_moment N = sum m_ij x_i v_j^T (kg m^2/s),
    which gives the moment of the Coriolis loads. m_ij is the consistent mass (m_i its row sums)."""

    mass: float
    first_moment: np.ndarray
    second_moment: np.ndarray
    linear_momentum: np.ndarray
    angular_momentum: np.ndarray
    velocity_moment: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    @staticmethod
    def zero() -> ArmInertia:
        return ArmInertia(0.0, np.zeros(3), np.zeros((3, 3)), np.zeros(3), np.zeros(3))

    def velocity_loads(self, w: np.ndarray) -> np.ndarray:
        """(6,): resultant force (N) and moment about the hub origin (N m) of the centrifugal and
        Coriolis loads on these nodes in a frame spinning at w (softquad.physics.frame):
        -w x (w x s) - 2 w x q,   -w x (J_O w) - 2 (w tr N - N^T w)."""
        s, q, N = self.first_moment, self.linear_momentum, self.velocity_moment
        J = self.inertia_about_origin
        force = -cross(w, cross(w, s)) - 2.0 * cross(w, q)
        moment = -cross(w, J @ w) - 2.0 * (w * np.trace(N) - N.T @ w)
        return np.concatenate([force, moment])

    @property
    def inertia_about_origin(self) -> np.ndarray:
        G = self.second_moment
        return np.trace(G) * np.eye(3) - G

    def mass_properties(self) -> MassProperties:
        """The same mass as a rigid body (com, inertia about the com), frozen in its shape."""
        if self.mass <= 0:
            return MassProperties.zero()
        com = self.first_moment / self.mass
        J = self.inertia_about_origin - self.mass * (float(com @ com) * np.eye(3) - np.outer(com, com))
        return MassProperties(self.mass, com, 0.5 * (J + J.T))


@runtime_checkable
class ArmSet(Protocol):
    """The four arms as the vehicle sees them (hub frame, SI). See the module docstring."""

    n_arms: int
    carries_rotor_loads: bool

    def reset(self) -> None:
        """Back to the rest shape (and the initial pressures)."""

    def rotor_positions(self) -> np.ndarray:
        """(n_arms, 3) m: rotor hub (thrust application point) of each arm, current shape."""

    def rotor_axes(self) -> np.ndarray:
        """(n_arms, 3): unit thrust axis n_i of each rotor, current shape."""

    def lumped_mass(self) -> MassProperties:
        """Mass that moves rigidly with the hub (kg, m, kg m^2 about its own com), hub frame."""

    def mass_kg(self) -> float:
        """All arm mass, motors and propellers included (kg): lumped or not."""

    def tip_displacements(self) -> np.ndarray:
        """(n_arms, 3) m: tip displacement from the rest pose, each in its own arm frame."""

    def inertia(self) -> ArmInertia:
        """The arm mass not in lumped_mass (deformable), current shape and velocity."""

    def settle(
        self,
        motion: HubMotion,
        rotor_thrusts_n: np.ndarray,
        rotor_torques_nm: np.ndarray,
        cavity_pressures_pa: np.ndarray,
    ) -> ArmStepResult:
        """Static equilibrium under these loads (the arms at rest in the hub frame); return the
        root wrench. What a vehicle starts from (its hover trim)."""

    def step(
        self,
        motion: HubMotion,
        rotor_thrusts_n: np.ndarray,
        rotor_torques_nm: np.ndarray,
        cavity_pressures_pa: np.ndarray,
        dt: float,
    ) -> ArmStepResult:
        """Advance the arms by dt under the hub motion (frozen over the step), the rotor loads
        (thrust along n_i, drag torque about n_i; used only if carries_rotor_loads) and the
        cavity pressures (n_arms, 4) Pa in cavity order 1..4; return the root wrench."""


def arm_yaws(n_arms: int = 4) -> np.ndarray:
    """Yaw (rad) of arm k about the hub z axis: k * 2 pi / n (quad_placements for n = 4)."""
    return np.arange(n_arms) * (2.0 * np.pi / n_arms)


def arm_rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def arm_root_positions(layout: ArmLayout) -> np.ndarray:
    yaws = arm_yaws(layout.count)
    return layout.frame_radius_m * np.stack([np.cos(yaws), np.sin(yaws), np.zeros_like(yaws)], axis=1)


def arm_body_mass(geometry: ArmGeometry, materials: str = "paper") -> MassProperties:
    """Mass properties of one bare arm (silicone actuator + TPU spine) in its arm frame.

    The actuator is its outer box less the spine slot and the four cavities, the spine a solid
    plate (softquad.arm.geometry), with the densities of softquad.arm.materials.
    """
    mats = arm_materials(materials)
    holes = [geometry.spine_box] + [geometry.cavity_box(i) for i in CAVITY_IDS]
    actuator = box_with_holes(mats.actuator_density, geometry.outer_box, holes)
    spine = box_with_holes(mats.spine_density, geometry.spine_box, [])
    return combine([actuator, spine])


def nominal_rotor_positions(layout: ArmLayout) -> np.ndarray:
    """(n, 3) m, hub frame: the rotor hub of each undeformed arm (tip point + motor offset)."""
    tip = layout.geometry.tip_point + layout.motor_offset_m
    roots = arm_root_positions(layout)
    return np.stack([roots[k] + arm_rotation(y) @ tip for k, y in enumerate(arm_yaws(layout.count))])


class RigidArms:
    """Undeformable arms: nominal rotor poses, all mass rigid with the hub, no root wrench.

    The arm bodies' mass comes from the arm geometry and materials; the motor and propeller are a
    point mass at each rotor hub. Cavity pressures are accepted and ignored (a rigid arm does
    not morph), so the same scenario runs with rigid and, in stage B, soft arms.
    """

    carries_rotor_loads = False

    def __init__(self, layout: ArmLayout, rotor: RotorParams):
        self.layout, self.rotor = layout, rotor
        self.n_arms = layout.count
        self._positions = nominal_rotor_positions(layout)
        self._axes = np.tile([0.0, 0.0, 1.0], (self.n_arms, 1))
        body = arm_body_mass(layout.geometry, layout.materials)
        roots = arm_root_positions(layout)
        parts = [
            body.rotated(arm_rotation(y)).translated(roots[k]) for k, y in enumerate(arm_yaws(self.n_arms))
        ]
        parts += [point_mass(rotor.mass_kg, p) for p in self._positions]
        self._mass = combine(parts)

    @classmethod
    def from_params(cls, params: VehicleParams) -> RigidArms:
        return cls(params.arms, params.rotor)

    def reset(self) -> None:
        return None

    def rotor_positions(self) -> np.ndarray:
        return self._positions.copy()

    def rotor_axes(self) -> np.ndarray:
        return self._axes.copy()

    def lumped_mass(self) -> MassProperties:
        return self._mass

    def mass_kg(self) -> float:
        return self._mass.mass

    def tip_displacements(self) -> np.ndarray:
        return np.zeros((self.n_arms, 3))

    def inertia(self) -> ArmInertia:
        return ArmInertia.zero()  # all arm mass is lumped into the hub

    def settle(
        self,
        motion: HubMotion,
        rotor_thrusts_n: np.ndarray,
        rotor_torques_nm: np.ndarray,
        cavity_pressures_pa: np.ndarray,
    ) -> ArmStepResult:
        return self.step(motion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa, 1.0)

    def step(
        self,
        motion: HubMotion,
        rotor_thrusts_n: np.ndarray,
        rotor_torques_nm: np.ndarray,
        cavity_pressures_pa: np.ndarray,
        dt: float,
    ) -> ArmStepResult:
        zero = np.zeros(3)
        return ArmStepResult(zero, zero.copy(), self.tip_displacements())
