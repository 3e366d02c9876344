"""Per-node rotations between two configurations of a System: what turns a held factorisation
of the Newton matrix into one that follows the body as it rotates (solvers.rotated_factor).

The rotation R_i of node i is that of the polar decomposition of the least-squares deformation
gradient of its one-ring (the nodes it shares an element with) from the anchor configuration X
to the current one x (Mueller et al. 2005, "Meshless deformations based on shape matching",
sec. 3.3, with the shape matrix inverted so that a thin ring's rotation is not biased):
    A_i = sum_j (x_j - x_i) (X_j - X_i)^T,  B_i = sum_j (X_j - X_i) (X_j - X_i)^T,
    F_i = A_i B_i^-1 = R_i S_i.
It is exact for a rigid motion. Where the polar iteration does not serve (det F_i <= 0) the
node keeps R_i = I.

One 3x3 block per node needs the reduced unknowns to be the x, y, z of whole nodes: this holds
for every System softquad builds (a fixed node is fixed in all three, a tie slave is eliminated
whole); `NodeRotations.build` returns None where it does not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softquad.fem import point_stress as ps
from softquad.fem.kernels import HAVE_NUMBA

__all__ = ["NodeRotations"]


def _rotations(nodes, ring_ptr, ring, X, x, R):
    """R[i] (row-major 9) of reduced node i = nodes[i], its one-ring ring[ring_ptr[i]:ring_ptr[i+1]]."""
    for i in range(len(nodes)):
        a = nodes[i]
        a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = a8 = 0.0  # A = sum dx dX^T
        b0 = b1 = b2 = b4 = b5 = b8 = 0.0  # B = sum dX dX^T (symmetric)
        for k in range(ring_ptr[i], ring_ptr[i + 1]):
            b = ring[k]
            p0, p1, p2 = X[b, 0] - X[a, 0], X[b, 1] - X[a, 1], X[b, 2] - X[a, 2]
            q0, q1, q2 = x[b, 0] - x[a, 0], x[b, 1] - x[a, 1], x[b, 2] - x[a, 2]
            a0 += q0 * p0
            a1 += q0 * p1
            a2 += q0 * p2
            a3 += q1 * p0
            a4 += q1 * p1
            a5 += q1 * p2
            a6 += q2 * p0
            a7 += q2 * p1
            a8 += q2 * p2
            b0 += p0 * p0
            b1 += p0 * p1
            b2 += p0 * p2
            b4 += p1 * p1
            b5 += p1 * p2
            b8 += p2 * p2
        cof, det = ps.cofactor((b0, b1, b2, b1, b4, b5, b2, b5, b8))  # B^-1 = cof(B) / det B
        Rt = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        if det > 0.0:
            A = (a0, a1, a2, a3, a4, a5, a6, a7, a8)
            F = (
                (A[0] * cof[0] + A[1] * cof[3] + A[2] * cof[6]) / det,
                (A[0] * cof[1] + A[1] * cof[4] + A[2] * cof[7]) / det,
                (A[0] * cof[2] + A[1] * cof[5] + A[2] * cof[8]) / det,
                (A[3] * cof[0] + A[4] * cof[3] + A[5] * cof[6]) / det,
                (A[3] * cof[1] + A[4] * cof[4] + A[5] * cof[7]) / det,
                (A[3] * cof[2] + A[4] * cof[5] + A[5] * cof[8]) / det,
                (A[6] * cof[0] + A[7] * cof[3] + A[8] * cof[6]) / det,
                (A[6] * cof[1] + A[7] * cof[4] + A[8] * cof[7]) / det,
                (A[6] * cof[2] + A[7] * cof[5] + A[8] * cof[8]) / det,
            )
            ok, Q = ps.polar(F)
            if ok:
                Rt = Q
        for k in range(9):
            R[i, k] = Rt[k]


def _rotate(R, v, transpose, out):
    """out[3i:3i+3] = R_i v[3i:3i+3] (or R_i^T v[3i:3i+3])."""
    for i in range(R.shape[0]):
        v0, v1, v2 = v[3 * i], v[3 * i + 1], v[3 * i + 2]
        if transpose:
            out[3 * i] = R[i, 0] * v0 + R[i, 3] * v1 + R[i, 6] * v2
            out[3 * i + 1] = R[i, 1] * v0 + R[i, 4] * v1 + R[i, 7] * v2
            out[3 * i + 2] = R[i, 2] * v0 + R[i, 5] * v1 + R[i, 8] * v2
        else:
            out[3 * i] = R[i, 0] * v0 + R[i, 1] * v1 + R[i, 2] * v2
            out[3 * i + 1] = R[i, 3] * v0 + R[i, 4] * v1 + R[i, 5] * v2
            out[3 * i + 2] = R[i, 6] * v0 + R[i, 7] * v1 + R[i, 8] * v2


if HAVE_NUMBA:  # pragma: no branch
    import numba

    _rotations = numba.njit(cache=True)(_rotations)
    _rotate = numba.njit(cache=True)(_rotate)


@dataclass(frozen=True)
class NodeRotations:
    """The one-rings of a System's reduced nodes, and the rotations between configurations."""

    nodes: np.ndarray  # (m,) full node index of reduced node i (unknowns 3i, 3i+1, 3i+2)
    ring_ptr: np.ndarray  # (m + 1,) CSR pointers into ring
    ring: np.ndarray  # full node indices of each reduced node's one-ring

    @classmethod
    def build(
        cls, free_dofs: np.ndarray, element_nodes: list[np.ndarray], n_nodes: int
    ) -> NodeRotations | None:
        """free_dofs: the full DOF of each reduced unknown (DofMap.free_dofs); element_nodes:
        (n_e, k) global node indices of each body's elements. None unless the reduced unknowns
        are whole nodes, x, y, z in order."""
        fd = np.asarray(free_dofs, dtype=np.int64)
        if len(fd) % 3 or len(fd) == 0:
            return None
        triples = fd.reshape(-1, 3)
        if not np.array_equal(triples, triples[:, :1] + np.arange(3)) or np.any(triples[:, 0] % 3):
            return None
        nodes = triples[:, 0] // 3
        pairs = []
        for conn in element_nodes:
            conn = np.asarray(conn, dtype=np.int64)
            k = conn.shape[1]
            for p in range(k):
                for q in range(k):
                    if p != q:
                        pairs.append(np.stack([conn[:, p], conn[:, q]], axis=1))
        edges = np.unique(np.concatenate(pairs), axis=0) if pairs else np.zeros((0, 2), np.int64)
        local = np.full(n_nodes, -1, dtype=np.int64)
        local[nodes] = np.arange(len(nodes))
        edges = edges[local[edges[:, 0]] >= 0]
        order = np.argsort(local[edges[:, 0]], kind="stable")
        edges = edges[order]
        counts = np.bincount(local[edges[:, 0]], minlength=len(nodes))
        ring_ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(nodes, ring_ptr, np.ascontiguousarray(edges[:, 1]))

    @property
    def n_unknowns(self) -> int:
        return 3 * len(self.nodes)

    def rotations(self, anchor: np.ndarray, current: np.ndarray) -> np.ndarray:
        """(m, 9) row-major R_i from the anchor nodal positions to the current ones (n_nodes, 3)."""
        R = np.empty((len(self.nodes), 9))
        _rotations(self.nodes, self.ring_ptr, self.ring, np.ascontiguousarray(anchor, dtype=float),
                   np.ascontiguousarray(current, dtype=float), R)  # fmt: skip
        return R

    @staticmethod
    def rotate(R: np.ndarray, v: np.ndarray, transpose: bool = False) -> np.ndarray:
        """Blockwise R v (or R^T v) of a reduced vector v."""
        out = np.empty_like(v, dtype=float)
        _rotate(R, np.ascontiguousarray(v, dtype=float), transpose, out)
        return out
