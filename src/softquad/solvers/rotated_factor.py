"""A held factorisation that follows the body's rotation (issue 11).

The elastic tangent is covariant under a rotation Q of the whole body: H(Q x) = Q H(x) Q^T
(frame indifference of every law). A stiff, slender part such as the arm's TPU spine turns
this into the main reason a held factor P of an older tangent goes stale: its axial stiffness,
turned by a rotation of 0.01 rad, leaks into the soft bending directions, and the chord
contraction of the paper arm's factor drops to 0.6-0.8 after one time step (largest |1 - lambda|
of P^-1 H, ad hoc power iteration). With the per-node rotations R_i from the factor's anchor
configuration to the current one (system.node_rotations), the rotated inverse
    P_R^-1 = R P^-1 R^T,   R = blockdiag(R_i),
is the held factor carried along by the local rotations, still symmetric positive definite; it
took that contraction from 0.81 to 0.19 after one step, and from 5.0 to 0.95 after four (the
same ad hoc measurement). The gradient is exact, so the minimiser and the convergence test do
not change; only the chord steps do.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from softquad.system.node_rotations import NodeRotations

__all__ = ["rotated_solve"]


def rotated_solve(
    solve: Callable[[np.ndarray], np.ndarray], R: np.ndarray
) -> Callable[[np.ndarray], np.ndarray]:
    """r -> R P^-1 R^T r, for solve(r) = P^-1 r and R (m, 9) the per-node rotations."""

    def apply(r: np.ndarray) -> np.ndarray:
        return NodeRotations.rotate(R, solve(NodeRotations.rotate(R, r, transpose=True)))

    return apply
