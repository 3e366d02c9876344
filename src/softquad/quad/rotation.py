"""Unit quaternions and rotation matrices (Hamilton convention, [w, x, y, z], body -> world).

A vector b in the body frame is ``R(q) b`` in the world frame. The kinematics of a body with
angular velocity ``omega`` expressed in the body frame are ``q_dot = 1/2 q (x) [0, omega]``
(e.g. Sola, "Quaternion kinematics for the error-state Kalman filter", 2017, eq. 201).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "cross",
    "hat",
    "vee",
    "quat_multiply",
    "quat_conjugate",
    "quat_to_rotmat",
    "rotmat_to_quat",
    "quat_from_rotvec",
    "quat_derivative",
    "quat_normalize",
    "rotation_angle",
    "yaw_of",
]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for (3,) or (n, 3) arrays (broadcasting); np.cross costs ~20x more for 3-vectors."""
    if a.ndim == 1 and b.ndim == 1:
        # Python floats: indexing a NumPy 3-vector costs ~1 us per element, tolist() 4x less.
        a0, a1, a2 = a.tolist()
        b0, b1, b2 = b.tolist()
        return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
    # Filled in place: np.stack costs more than the arithmetic on a handful of rows.
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), dtype=np.result_type(a, b, 1.0))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def hat(v: np.ndarray) -> np.ndarray:
    """Skew matrix with hat(v) @ w == cross(v, w)."""
    x, y, z = np.asarray(v, dtype=float).tolist()
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def vee(S: np.ndarray) -> np.ndarray:
    """Inverse of hat for a skew-symmetric S (the vee map of Lee et al. 2010)."""
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p (x) q of [w, x, y, z] quaternions."""
    pw, px, py, pz = np.asarray(p, dtype=float).tolist()
    qw, qx, qy, qz = np.asarray(q, dtype=float).tolist()
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_to_rotmat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion [w, x, y, z] (body -> world)."""
    w, x, y, z = np.asarray(q, dtype=float).tolist()
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotmat_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion [w, x, y, z] with w >= 0 of a rotation matrix (Shepperd's method)."""
    tr = np.trace(R)
    diag = np.diag(R)
    k = int(np.argmax(np.r_[tr, diag]))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q = q / np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def quat_from_rotvec(phi: np.ndarray) -> np.ndarray:
    """Exponential map: the unit quaternion of a rotation by |phi| about phi / |phi|."""
    angle = float(np.linalg.norm(phi))
    if angle < 1e-12:
        # second-order series keeps the result unit to round-off for tiny angles
        q = np.array([1.0 - angle * angle / 8.0, *(0.5 * np.asarray(phi, dtype=float))])
        return q / np.linalg.norm(q)
    axis = np.asarray(phi, dtype=float) / angle
    return np.array([np.cos(angle / 2), *(np.sin(angle / 2) * axis)])


def quat_derivative(q: np.ndarray, omega_body: np.ndarray) -> np.ndarray:
    """q_dot = 1/2 q (x) [0, omega] for a body-frame angular velocity."""
    return 0.5 * quat_multiply(q, np.array([0.0, *omega_body]))


def quat_normalize(q: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(q))
    if not np.isfinite(n) or n < 1e-9:
        raise FloatingPointError(f"quaternion {q} cannot be normalised (norm {n})")
    return q / n


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle (rad) of the relative rotation R_a^T R_b, in [0, pi]."""
    c = 0.5 * (np.trace(R_a.T @ R_b) - 1.0)
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def yaw_of(R: np.ndarray) -> float:
    """Heading (rad) of the body x axis projected on the world x-y plane."""
    return float(np.arctan2(R[1, 0], R[0, 0]))
