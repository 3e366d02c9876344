"""The compliant (sensitivity-aware) mixer: allocation with the wrench the arms will deliver.

The morphing mixer solves A(q) T = [f, M] with the geometry A(q) of the current rotor poses
(softquad.quad.allocation). On soft arms the poses themselves follow the thrusts: a change of
the thrusts changes the tip loads, the arms deflect, and the rotor axes and points move. On
the coarse PMSQ arm that reverses the yaw authority of differential thrust (docs/flight.md,
"What is left out"): per newton of pair difference, A expects +0.0231 N m of yaw moment and
the settled arms deliver -0.0356 N m. This mixer allocates with the derivative of the settled
wrench instead (softquad.quad.compliance, eq. 1-5):

    B_eff = dW/dT = B(q) + D,   D_k = (dW/dq_k) K_k^-1 phi_k                        (compliance eq. 4)

and, since W(T) = B(q(T)) T is not linear in T, linearises it about the thrusts T0 that load
the arms now (the current rotor speeds, k_T Omega^2):

    W(T) ~ B(q) T0 + B_eff (T - T0) = B_eff T + w0,   w0 = -D T0,                     (6)

so the thrusts solve the rows (z, Mx, My, Mz) of B_eff T = [f, M] - w0 (least squares; yaw
given up first under saturation, as the other mixers: softquad.quad.allocation.allocate with
an offset). At T = T0 the three mixers agree when A(q) T0 = [f, M]; they differ in how a
change of the command is spread over the rotors. With rigid arms D = 0 and the mixer is the
morphing one. D comes from the ROM arms' reduced tangent (refreshed every `refresh_every`
control steps), or, for FEM arms, from differences of the settled wrench at the flight's start
(the hover trim), held (softquad.quad.compliance).

The linearisation point T0 is the thrust the arms carry now, and (6) is right once they have
settled there. While they have not, w0 = -D T0 follows the motors with the instantaneous
geometry B instead of B_eff, and the command T = B_eff^-1 ([f, M] - w0) feeds back on itself
with the gain I - B_eff^-1 B (1.83 in the pair mode of the coarse arms at hover). With
`offset_time_constant_s` tau > 0, w0 is low-passed (backward Euler, time constant tau):

    w0_k = w0_k-1 + dt / (tau + dt) (-D T0 - w0_k-1),                                     (7)

so that it stands for the settled state when tau is longer than the arms' response (default
0: no filter).

What no static mixer fixes (measured, coarse flight ROM, hub held, thrust pair difference
stepped by 0.05 N at the hover trim): the yaw moment per newton of pair difference is
+0.024 N m at once (the geometry, what the morphing mixer uses), crosses zero after 22 ms as
the arms deflect, overshoots to -0.069 N m at 80 ms and rings at 5-7 Hz, lightly damped, about
the settled -0.029 N m (what this mixer uses; compliance eq. 4 gives -0.0292). The yaw plant
is non-minimum phase. With the morphing mixer the low-frequency loop has the wrong sign and
diverges whatever the gains; with this one the low-frequency sign is right, but a yaw loop
as fast as the arms (21 rad/s, the TOML's) still rings up through the reversed
high-frequency sign and the arm mode. The yaw loop must be slower than the arms settle
(benchmarks/bench_mixers.py --yaw-offset).

The allocation residual it reports is that of the linear model (6); the flight log's moment
error is the geometric one of the current poses, which this mixer does not zero by design.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from softquad.errors import SceneError
from softquad.quad.allocation import Allocation, allocate, allocation_inverse, wrench_matrix
from softquad.quad.compliance import Compliance, make_compliance

__all__ = ["CompliantMixer"]


class CompliantMixer:
    """Allocation with the settled-wrench Jacobian B + D (module docstring) for one vehicle."""

    name = "compliant"

    def __init__(
        self,
        vehicle: Any,
        spins: np.ndarray,
        kappa: float,
        thrust_min: float,
        thrust_max: float,
        refresh_every: int = 10,
        compliance: Compliance | None = None,
        offset_time_constant_s: float = 0.0,
    ):
        if not (np.isfinite(offset_time_constant_s) and offset_time_constant_s >= 0):
            raise SceneError(
                f"compliant mixer: offset_time_constant_s must be >= 0 s, got {offset_time_constant_s}"
            )
        self.vehicle = vehicle
        self.offset_time_constant_s = float(offset_time_constant_s)
        self.offset: np.ndarray | None = None  # the (filtered) w0 of eq. (6)
        self.spins, self.kappa = np.asarray(spins, float), float(kappa)
        self.thrust_min, self.thrust_max = thrust_min, thrust_max
        if compliance is None:
            compliance = make_compliance(vehicle.arms, refresh_every)
        self.compliance = compliance
        self.last_matrix: np.ndarray | None = None  # the last B_eff (6, n)

    def effective_matrix(self, positions: np.ndarray, axes: np.ndarray, thrusts: np.ndarray) -> np.ndarray:
        """B_eff (6, n) = B(q) + D at the current poses and thrusts (N)."""
        B = wrench_matrix(positions, axes, self.spins, self.kappa)
        return B + self.compliance.correction(self.vehicle, thrusts)

    def __call__(self, f: float, M: np.ndarray, positions: np.ndarray, axes: np.ndarray) -> Allocation:
        T0 = self.vehicle.rotor_thrusts()
        B = wrench_matrix(positions, axes, self.spins, self.kappa)
        D = self.compliance.correction(self.vehicle, T0)
        B_eff = B + D
        self.last_matrix = B_eff
        offset = -D @ T0  # (6): w0 of eq. (6)
        tau = self.offset_time_constant_s
        if tau > 0 and self.offset is not None:  # eq. (7): w0 low-passed
            dt = self.vehicle.params.control.dt
            offset = self.offset + (dt / (tau + dt)) * (offset - self.offset)
        self.offset = offset
        return allocate(f, M, B_eff, self.thrust_min, self.thrust_max, allocation_inverse(B_eff[2:]), offset)
