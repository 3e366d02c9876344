"""Compiled rigid-hub quantities of one soft control step (softquad.quad.vehicle).

The NumPy functions of softquad.quad.coupling (momentum_map, composite_com, rotor_wrench_world,
rigid_frame_acceleration) and softquad.quad.dynamics (rk4_step) are the reference; these
kernels are the same formulas in scalar loops, for 3-vectors and 3 x 3 matrices where a NumPy
call costs more than its arithmetic (tests/test_quad_fast_kernels.py checks them against the
reference on random inputs). The hub's constant parts (its spatial inertia K_hub about the
hub origin, its inertia J_O about the origin, the rigid body's inverse inertia) are computed
once by the caller.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "momentum_map",
    "composite_com",
    "rotor_wrench_world",
    "rigid_frame_acceleration",
    "locked_inertia",
    "rk4_step",
    "exchange_impulse",
]


@numba.njit(cache=True)
def _cross(a, b):  # pragma: no cover - compiled
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@numba.njit(cache=True)
def _hat(v):  # pragma: no cover - compiled
    H = np.zeros((3, 3))
    H[0, 1], H[0, 2], H[1, 2] = -v[2], v[1], -v[0]
    H[1, 0], H[2, 0], H[2, 1] = v[2], -v[1], v[0]
    return H


@numba.njit(cache=True)
def _mv(A, x):  # pragma: no cover - compiled
    y = np.zeros(3)
    for i in range(3):
        y[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]
    return y


@numba.njit(cache=True)
def _mm(A, B):  # pragma: no cover - compiled
    C = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            C[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
    return C


@numba.njit(cache=True)
def _inertia_about_origin(G):  # pragma: no cover - compiled
    J = -G.copy()
    tr = G[0, 0] + G[1, 1] + G[2, 2]
    for i in range(3):
        J[i, i] += tr
    return J


@numba.njit(cache=True)
def momentum_map(R, c, m_h, c_h, J_h, m_a, s, G, q, hm, about):  # pragma: no cover - compiled
    """(A (6, 6), b (6,)) of coupling.momentum_map (arms: mass m_a, first moment s, second
    moment G, linear and angular momentum q, hm)."""
    r_O = c - _mv(R, c_h)
    Pa_w = _hat(m_a * c_h - s)
    S = _hat(s)
    RPa = _mm(R, Pa_w)
    A = np.zeros((6, 6))
    for i in range(3):
        A[i, i] = m_h + m_a
    A[:3, 3:] = RPa
    A[3:, :3] = m_h * _hat(c - about) + m_a * _hat(r_O - about) + _mm(_mm(R, S), R.T)
    J_a = _inertia_about_origin(G)
    A[3:, 3:] = _mm(R, J_h) + _mm(_hat(r_O - about), RPa) + _mm(R, _mm(S, _hat(c_h)) + J_a)
    b = np.zeros(6)
    Rq = _mv(R, q)
    b[:3] = Rq
    b[3:] = _cross(r_O - about, Rq) + _mv(R, hm)
    return A, b


@numba.njit(cache=True)
def composite_com(R, c, m_h, c_h, m_a, s):  # pragma: no cover - compiled
    r_O = c - _mv(R, c_h)
    return (m_h * c + m_a * r_O + _mv(R, s)) / (m_h + m_a)


@numba.njit(cache=True)
def rotor_wrench_world(R, position, hub_com, points, axes, thrusts, torques, about):  # pragma: no cover
    """(F (3,), M (3,)) of coupling.rotor_wrench_world."""
    r_O = position - _mv(R, hub_com)
    F = np.zeros(3)
    M = np.zeros(3)
    Qn = np.zeros(3)
    for i in range(points.shape[0]):
        f = _mv(R, thrusts[i] * axes[i])
        F += f
        M += _cross(r_O + _mv(R, points[i]) - about, f)
        Qn += torques[i] * axes[i]
    return F, M + _mv(R, Qn)


@numba.njit(cache=True)
def locked_inertia(K_hub, m_a, s, G):  # pragma: no cover - compiled
    """(6, 6) coupling.locked_inertia with K_hub = spatial_inertia(hub)."""
    K = K_hub.copy()
    Sh = _hat(s)
    for i in range(3):
        K[i, i] += m_a
    K[:3, 3:] -= Sh
    K[3:, :3] += Sh
    K[3:, 3:] += _inertia_about_origin(G)
    return K


@numba.njit(cache=True)
def rigid_frame_acceleration(
    K_hub, m_h, c_h, J_O, m_a, s, G, q, N, w, points, axes, thrusts, torques, g_hub
):  # pragma: no cover - compiled
    """(6,) A_ext of coupling.rigid_frame_acceleration; K_hub = spatial_inertia(hub),
    J_O = hub.inertia_about(0)."""
    W = np.zeros(6)
    for i in range(points.shape[0]):
        f = thrusts[i] * axes[i]
        W[:3] += f
        W[3:] += _cross(points[i], f) + torques[i] * axes[i]
    J_a = _inertia_about_origin(G)
    # ArmInertia.velocity_loads(w): centrifugal and Coriolis resultants
    W[:3] += -_cross(w, _cross(w, s)) - 2.0 * _cross(w, q)
    trN = N[0, 0] + N[1, 1] + N[2, 2]
    W[3:] += -_cross(w, _mv(J_a, w)) - 2.0 * (w * trN - _mv(N.T, w))
    W[:3] -= m_h * _cross(w, _cross(w, c_h))
    W[3:] -= _cross(w, _mv(J_O, w))
    A = np.linalg.solve(locked_inertia(K_hub, m_a, s, G), W)
    A[:3] += g_hub
    return A


@numba.njit(cache=True)
def _rotmat(q):  # pragma: no cover - compiled
    """rotation.quat_to_rotmat."""
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    R = np.empty((3, 3))
    R[0, 0], R[0, 1], R[0, 2] = 1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)
    R[1, 0], R[1, 1], R[1, 2] = 2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)
    R[2, 0], R[2, 1], R[2, 2] = 2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)
    return R


@numba.njit(cache=True)
def exchange_impulse(
    x, dt, thrusts, torques, rho, P0, L0, F0, M0, m_total, gravity, m_h, c_h, J_h, m_a, s, G, q, hm,
    points, axes,
):  # fmt: skip  # pragma: no cover - compiled
    """Quadrotor's momentum-consistent end of a soft step (vehicle module docstring) on the
    state vector x (changed in place and returned): the composite com moves by
    dt (P0 + P1) / (2 m) and the hub velocity makes the total momentum (P1, L1)."""
    R1 = _rotmat(x[6:10])
    weight = m_total * gravity
    F1, _ = rotor_wrench_world(R1, x[0:3], c_h, points, axes, thrusts, torques, rho)
    P1 = P0 + dt * (weight + 0.5 * (F0 + F1))
    c_target = rho + 0.5 * dt * (P0 + P1) / m_total
    x[0:3] += c_target - composite_com(R1, x[0:3], m_h, c_h, m_a, s)
    _, M1 = rotor_wrench_world(R1, x[0:3], c_h, points, axes, thrusts, torques, rho)
    L1 = L0 + dt * (0.5 * (M0 + M1) + 0.5 * _cross(c_target - rho, weight))
    A, b = momentum_map(R1, x[0:3], m_h, c_h, J_h, m_a, s, G, q, hm, rho)
    rhs = np.empty(6)
    rhs[:3] = P1
    rhs[3:] = L1
    y = np.linalg.solve(A, rhs - b)
    x[3:6] = y[:3]
    x[10:13] = y[3:]
    return x


@numba.njit(cache=True)
def _derivative(
    x, cmd, mass, J, J_inv, gravity, wpt, k_t, apply_rotor, tau, f_extra, t_extra
):  # pragma: no cover - compiled
    """dynamics.state_derivative (extra wrench always given: zeros for none)."""
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    R = _rotmat(x[6:10])
    speeds = x[13:]
    force = f_extra.copy()
    torque = t_extra.copy()
    if apply_rotor:
        wr = np.dot(wpt, k_t * speeds**2)
        force = wr[:3] + f_extra
        torque = wr[3:] + t_extra
    w = x[10:13]
    dx = np.empty_like(x)
    dx[0:3] = x[3:6]
    dx[3:6] = gravity + _mv(R, force) / mass
    wx, wy, wz = w[0], w[1], w[2]
    # 1/2 q (x) [0, w] (rotation.quat_multiply with p = q, q = [0, w])
    dx[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    dx[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    dx[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    dx[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    dx[10:13] = _mv(J_inv, torque - _cross(w, _mv(J, w)))
    dx[13:] = (cmd - speeds) / tau
    return dx


@numba.njit(cache=True)
def rk4_step(
    x, cmd, dt, substeps, mass, J, J_inv, gravity, wpt, k_t, apply_rotor, tau, f_extra, t_extra
):  # pragma: no cover - compiled
    """`substeps` of dynamics.rk4_step of length dt (cmd already clipped), each with the
    quaternion normalised; returns (x1, ok) with ok False where x1 is not finite."""
    args = (mass, J, J_inv, gravity, wpt, k_t, apply_rotor, tau, f_extra, t_extra)
    for _ in range(substeps):
        k1 = _derivative(x, cmd, *args)
        k2 = _derivative(x + 0.5 * dt * k1, cmd, *args)
        k3 = _derivative(x + 0.5 * dt * k2, cmd, *args)
        k4 = _derivative(x + dt * k3, cmd, *args)
        x = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        n = np.sqrt(x[6] ** 2 + x[7] ** 2 + x[8] ** 2 + x[9] ** 2)
        if not (np.isfinite(n) and n >= 1e-9):
            return x, False
        x[6:10] = x[6:10] / n
        for v in x:
            if not np.isfinite(v):
                return x, False
    return x, True
