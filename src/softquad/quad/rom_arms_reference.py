"""The NumPy versions of RomArms' compiled per-step quantities (softquad.quad.rom_coupling_kernel):
the reference the kernels are tested against (tests/test_quad_fast_kernels.py)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from softquad.quad.arms import ArmInertia, HubMotion
from softquad.quad.coupling import locked_inertia
from softquad.quad.rom_arm_ops import LEVI_CIVITA
from softquad.quad.rotation import cross, hat

if TYPE_CHECKING:
    from softquad.quad.rom_arms import RomArms

__all__ = [
    "arm_inertia_reference",
    "external_wrench_reference",
    "rotor_poses_reference",
    "held_wrench_reference",
]


def arm_inertia_reference(
    arms: RomArms, a: np.ndarray, v: np.ndarray, b: np.ndarray | None = None
) -> ArmInertia:
    """RomArms._arm_inertia in NumPy (rom_coupling_kernel.arm_moments' reference)."""
    ops = arms.ops
    m, R, o = ops.mass, arms.rotations, arms.offsets
    b = a if b is None else b
    sa = np.einsum("kij,kj->ki", R, ops.S0 + a @ ops.B)  # (4, 3) R s_loc
    sb = sa if b is a else np.einsum("kij,kj->ki", R, ops.S0 + b @ ops.B)
    ea = (a @ ops.flat_e.T).reshape(4, 3, 3)
    eb = ea if b is a else (b @ ops.flat_e.T).reshape(4, 3, 3)
    Ca = (a @ ops.stacked_C).reshape(4, 9, arms.r)  # a^T C_lm for every (l, m)
    G_loc = ops.G0 + eb.transpose(0, 2, 1) + ea + np.einsum("knr,kr->kn", Ca, b).reshape(4, 3, 3)
    N_loc = (v @ ops.flat_e.T).reshape(4, 3, 3).transpose(0, 2, 1) + np.einsum("knr,kr->kn", Ca, v).reshape(
        4, 3, 3
    )
    q = np.einsum("kij,kj->ki", R, v @ ops.B)  # (4, 3)
    RGR = np.einsum("kij,kjl,kml->im", R, G_loc, R)
    RNR = np.einsum("kij,kjl,kml->im", R, N_loc, R)
    h_loc = np.einsum("klm,alm->ak", LEVI_CIVITA, N_loc)
    s_tot = m * o.sum(axis=0) + sa.sum(axis=0)
    G = m * o.T @ o + o.T @ sb + sa.T @ o + RGR
    h = cross(o, q).sum(axis=0) + np.einsum("kij,kj->i", R, h_loc)
    N = o.T @ q + RNR
    return ArmInertia(4 * m, s_tot, G, q.sum(axis=0), h, N)


def external_wrench_reference(
    arms: RomArms, motion: HubMotion, thrusts, torques, inert: ArmInertia
) -> np.ndarray:
    """RomArms._external_wrench in NumPy (rom_coupling_kernel.external_wrench's reference)."""
    b = np.asarray(motion.gravity, float) - np.asarray(motion.linear_acceleration, float)
    al = np.asarray(motion.angular_acceleration, float)
    G, N = inert.second_moment, inert.velocity_moment
    J = np.trace(G) * np.eye(3) - G
    w = np.asarray(motion.angular_velocity, float)
    Wx = hat(w)
    W = np.empty(6)  # ArmInertia.velocity_loads (centrifugal, Coriolis), then the rest
    W[:3] = -Wx @ (Wx @ inert.first_moment) - 2.0 * Wx @ inert.linear_momentum
    W[3:] = -Wx @ (J @ w) - 2.0 * (w * np.trace(N) - N.T @ w)
    W[:3] += inert.mass * b - cross(al, inert.first_moment)
    W[3:] += cross(inert.first_moment, b) - J @ al
    pts, axes = rotor_poses_reference(arms)
    forces = np.asarray(thrusts, float)[:, None] * axes
    W[:3] += forces.sum(axis=0)
    W[3:] += (cross(pts, forces) + np.asarray(torques, float)[:, None] * axes).sum(axis=0)
    return W


def rotor_poses_reference(arms: RomArms) -> tuple[np.ndarray, np.ndarray]:
    """RomArms._rotor_poses in NumPy (RomArmOperators.rotor_points_axes), uncached."""
    p, n = arms.ops.rotor_points_axes(arms.a)
    pts = arms.offsets + np.einsum("kij,kj->ki", arms.rotations, p)
    return pts, np.einsum("kij,kj->ki", arms.rotations, n)


def held_wrench_reference(
    arms: RomArms, a1: np.ndarray, a0: np.ndarray, v0: np.ndarray, h: float
) -> np.ndarray:
    """The held (inertia + coupling) part of RomArms._implicit_step's root wrench in NumPy, for
    the step a0 -> a1 (hub coupling with the rows and K of arms._coupling, old moments at a0)."""
    d = a1 - a0 - h * v0
    held = np.zeros(6)
    for k in range(4):
        held -= arms._rigid_rows_hub(k, a1[k]) @ d[k] / h**2
    if arms.hub is not None:
        old = arm_inertia_reference(arms, a0, v0)
        U_T_d = sum(arms._rigid_rows_hub(k, a0[k]) @ d[k] for k in range(4))
        A_rel = -np.linalg.solve(locked_inertia(arms.hub, old), U_T_d) / h**2
        new = arm_inertia_reference(arms, a1, np.zeros_like(a1), a0)  # cross moment x_new, x_old
        lin, ang = A_rel[:3], A_rel[3:]
        Gno = new.second_moment
        held[:3] -= new.mass * lin + cross(ang, old.first_moment)
        held[3:] -= cross(new.first_moment, lin) + ang * np.trace(Gno) - Gno.T @ ang
    return held
