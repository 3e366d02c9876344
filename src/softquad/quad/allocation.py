"""Control allocation: rotor thrusts for a commanded collective thrust f and body moment M.

Rotor i at r_i (body frame, from the com) with unit axis n_i and spin sign s_i contributes per
newton of thrust the body wrench ``b_i = [n_i ; r_i x n_i + s_i kappa n_i]``, kappa = k_Q / k_T
(softquad.quad.dynamics). The full map is ``B = [b_1 .. b_n]`` (6 x n). The geometric controller
asks for ``[f, M]``: thrust along the body z axis and the three moments; these are rows
(z, Mx, My, Mz) of B, the 4 x n matrix ``A`` whose column i is ``[n_i . e3 ; r_i x n_i + s_i
kappa n_i]`` (rom-and-flight-notes.md, "Allocation"). With tilted rotors B has lateral force
rows too that four rotors cannot also zero: the thrusts solve the 4 achievable components in
the least-squares sense (exactly when A is invertible) and the lateral force they leave is
reported, as is the residual of [f, M].

* ``FixedMixer`` builds A once from the nominal rotor poses.
* ``MorphingMixer`` rebuilds A at every call from the current (deformed) rotor poses.
* ``CompliantMixer`` (softquad.quad.sensitivity_mixer) allocates with the derivative of the
  wrench the arms deliver once settled, B(q) + D, for soft arms whose deflection follows the
  thrusts.

Saturation (thrusts in [T_min, T_max]): the yaw moment is given up first. The thrusts are affine
in a yaw scale a in [0, 1], T(a) = T_0 + a T_z; the largest feasible a is kept, and whatever is
still out of bounds at a = 0 is clipped (roll/pitch/collective then lose accuracy; flagged).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from softquad.errors import SceneError
from softquad.quad.rotation import cross

__all__ = [
    "wrench_matrix",
    "allocation_matrix",
    "Allocation",
    "allocate",
    "allocation_inverse",
    "Mixer",
    "FixedMixer",
    "MorphingMixer",
    "make_mixer",
    "MIXERS",
]

#: The mixer names make_mixer accepts (the CLI's --mixer choices).
MIXERS = ("morphing", "fixed", "compliant")
#: s, the compliant mixer's offset filter (softquad.quad.sensitivity_mixer eq. 7) as make_mixer
#: builds it: longer than the coarse arms' settling after a thrust step (~0.1 s, ringing at
#: 5-7 Hz); on the coarse ROM arms it kept a yaw-offset hover bounded (max 3.0 deg against
#: 10.2 deg unfiltered, yaw loop at 5 rad/s; benchmarks/bench_mixers.py --yaw-offset).
COMPLIANT_OFFSET_TAU_S = 0.3


def wrench_matrix(positions: np.ndarray, axes: np.ndarray, spins: np.ndarray, kappa: float) -> np.ndarray:
    """B (6, n): body force and torque per newton of each rotor's thrust."""
    positions, axes = np.asarray(positions, float), np.asarray(axes, float)
    torque = cross(positions, axes) + (np.asarray(spins, float) * kappa)[:, None] * axes
    return np.vstack([axes.T, torque.T])


def allocation_matrix(positions: np.ndarray, axes: np.ndarray, spins: np.ndarray, kappa: float) -> np.ndarray:
    """A (4, n): rows (f along body z, Mx, My, Mz) of the wrench matrix."""
    return wrench_matrix(positions, axes, spins, kappa)[2:]


@dataclass(frozen=True)
class Allocation:
    """Result of one allocation: thrusts (n,) N within bounds; what they achieve."""

    thrusts_n: np.ndarray
    wrench: np.ndarray  # (6,) body force (N) and torque (N m) of the thrusts
    residual: np.ndarray  # (4,) achieved - commanded [f, M], before saturation effects: 0 if exact
    yaw_scale: float  # 1: the yaw moment was kept in full
    saturated: bool


def allocation_inverse(A: np.ndarray) -> np.ndarray:
    """Least-squares inverse of A (4, n): A^-1 when square and well conditioned, else pinv.

    The 1-norm condition number |A|_1 |A^-1|_1 decides (cheap next to an SVD per control step).
    """
    if A.shape[0] == A.shape[1]:
        try:
            inv = np.linalg.inv(A)
            if np.linalg.norm(A, 1) * np.linalg.norm(inv, 1) < 1e10:
                return inv
        except np.linalg.LinAlgError:
            pass
    return np.linalg.pinv(A)


def allocate(
    f: float,
    M: np.ndarray,
    B: np.ndarray,
    thrust_min: float,
    thrust_max: float,
    inverse: np.ndarray | None = None,
    offset: np.ndarray | None = None,
) -> Allocation:
    """Thrusts for [f, M] with the wrench matrix B, yaw given up first under saturation.

    `inverse` is the least-squares inverse of A = B[2:] (allocation_inverse), computed here
    unless given. `offset` (6,): the wrench is affine in the thrusts, W(T) = B T + offset (a
    linearisation about other thrusts, softquad.quad.sensitivity_mixer); None: W = B T.
    """
    A = B[2:]
    if inverse is None:
        inverse = allocation_inverse(A)
    target = np.array([f, M[0], M[1], M[2]])
    if offset is None:
        t0 = inverse[:, :3] @ target[:3]  # thrusts for [f, Mx, My, 0]
    else:  # thrusts for [f, Mx, My, 0] of the affine wrench
        t0 = inverse @ (np.array([f, M[0], M[1], 0.0]) - offset[2:])
    tz = inverse[:, 3] * target[3]  # added by the yaw moment
    residual = A @ (t0 + tz) - target
    if offset is not None:
        residual = residual + offset[2:]
    t0_ok = bool(np.all(t0 >= thrust_min - 1e-12) and np.all(t0 <= thrust_max + 1e-12))
    a = 0.0
    if t0_ok:
        # thrust_min <= t0 + a tz <= thrust_max for every rotor: an interval of a containing 0
        moving = np.abs(tz) > 1e-15
        bound = np.where(tz[moving] > 0, thrust_max - t0[moving], thrust_min - t0[moving]) / tz[moving]
        a = float(min(1.0, bound.min())) if bound.size else 1.0
    thrusts = t0 + a * tz
    clipped = np.clip(thrusts, thrust_min, thrust_max)
    saturated = a < 1.0 or bool(np.any(clipped != thrusts))
    wrench = B @ clipped if offset is None else B @ clipped + offset
    return Allocation(clipped, wrench, residual, a, saturated)


class Mixer(Protocol):
    name: str

    def __call__(self, f: float, M: np.ndarray, positions: np.ndarray, axes: np.ndarray) -> Allocation:
        """Thrusts for [f, M]; positions (n, 3) m from the com and axes (n, 3) are the current poses."""


class FixedMixer:
    """Allocation from the nominal rotor poses, built once (ignores the current poses)."""

    name = "fixed"

    def __init__(
        self,
        positions: np.ndarray,
        axes: np.ndarray,
        spins: np.ndarray,
        kappa: float,
        thrust_min: float,
        thrust_max: float,
    ):
        self.B = wrench_matrix(positions, axes, spins, kappa)
        self.inverse = allocation_inverse(self.B[2:])
        self.thrust_min, self.thrust_max = thrust_min, thrust_max

    def __call__(self, f: float, M: np.ndarray, positions: np.ndarray, axes: np.ndarray) -> Allocation:
        return allocate(f, M, self.B, self.thrust_min, self.thrust_max, self.inverse)


class MorphingMixer:
    """Allocation rebuilt at every call from the current rotor positions and axes."""

    name = "morphing"

    def __init__(self, spins: np.ndarray, kappa: float, thrust_min: float, thrust_max: float):
        self.spins, self.kappa = np.asarray(spins, float), float(kappa)
        self.thrust_min, self.thrust_max = thrust_min, thrust_max

    def matrix(self, positions: np.ndarray, axes: np.ndarray) -> np.ndarray:
        return wrench_matrix(positions, axes, self.spins, self.kappa)

    def __call__(self, f: float, M: np.ndarray, positions: np.ndarray, axes: np.ndarray) -> Allocation:
        return allocate(f, M, self.matrix(positions, axes), self.thrust_min, self.thrust_max)


def make_mixer(
    kind: str,
    nominal_positions: np.ndarray,
    nominal_axes: np.ndarray,
    spins: np.ndarray,
    kappa: float,
    thrust_min: float,
    thrust_max: float,
    vehicle: Any = None,
) -> Mixer:
    """'fixed', 'morphing' or 'compliant' (the one place a string picks the mixer); the
    compliant mixer (softquad.quad.sensitivity_mixer) needs the vehicle, whose arms it reads."""
    if kind == "fixed":
        return FixedMixer(nominal_positions, nominal_axes, spins, kappa, thrust_min, thrust_max)
    if kind == "morphing":
        return MorphingMixer(spins, kappa, thrust_min, thrust_max)
    if kind == "compliant":
        if vehicle is None:
            raise SceneError("the compliant mixer needs the vehicle (make_mixer(..., vehicle=quad))")
        from softquad.quad.sensitivity_mixer import CompliantMixer

        return CompliantMixer(
            vehicle, spins, kappa, thrust_min, thrust_max, offset_time_constant_s=COMPLIANT_OFFSET_TAU_S
        )
    raise SceneError(f"unknown mixer {kind!r}; use one of {MIXERS} (default 'morphing')")
