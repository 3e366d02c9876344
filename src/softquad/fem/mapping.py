"""Barycentric mappings: an auxiliary surface (visual or collision mesh) that follows a body.

SOFA's BarycentricMapping: each point of the surface is interpolated from the nodes of the
volume element that contains it at rest, x_p = sum_a N_a(xi_p) x_a, so the surface moves with the
volume (and forces on it map back by the transpose, J^T). The weights are computed once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from softquad.fem.locate import interpolation_weights


@dataclass(frozen=True)
class BarycentricMapping:
    """points_out = J @ points_in, with J (k, n_nodes) sparse, rows summing to one."""

    matrix: sp.csr_matrix
    triangles: np.ndarray  # (t, 3) connectivity of the mapped surface

    @classmethod
    def build(
        cls,
        volume_points: np.ndarray,
        tets: np.ndarray,
        surface_points: np.ndarray,
        triangles: np.ndarray,
        node_offset: int = 0,
        n_nodes: int | None = None,
    ) -> BarycentricMapping:
        nodes, w = interpolation_weights(volume_points, tets, surface_points, what="surface point")
        k, nn = nodes.shape
        n = n_nodes if n_nodes is not None else len(volume_points) + node_offset
        J = sp.csr_matrix(
            (w.ravel(), (np.repeat(np.arange(k), nn), (nodes + node_offset).ravel())), shape=(k, n)
        )
        return cls(J, np.asarray(triangles, dtype=np.int64))

    def apply(self, positions: np.ndarray) -> np.ndarray:
        """Mapped surface point positions (k, 3) from the volume's node positions (n, 3)."""
        return self.matrix @ positions

    def transpose_forces(self, forces: np.ndarray) -> np.ndarray:
        """Nodal forces (n, 3) equivalent to forces (k, 3) applied at the surface points."""
        return self.matrix.T @ forces
