"""Lagrange shape functions of 4/10-node tetrahedra and 3/6-node triangles (VTK node order)."""

from __future__ import annotations

import numpy as np

from softquad.mesh.tetmesh import TET10_EDGES, TRI6_EDGES


def _tet_barycentric(p: np.ndarray) -> np.ndarray:
    """(q,3) reference coordinates -> (q,4) barycentric L0..L3; L_{i+1} = p_i."""
    return np.column_stack([1.0 - p.sum(axis=1), p])


# dL_i / d(xi, eta, zeta): constant.
_DL_TET = np.array([[-1.0, -1.0, -1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


def tet_shape(p: np.ndarray, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Shape functions N (q, nodes) and reference gradients dN/dxi (q, nodes, 3) at points p."""
    L = _tet_barycentric(np.atleast_2d(p))
    q = len(L)
    if nodes == 4:
        return L, np.broadcast_to(_DL_TET, (q, 4, 3)).copy()
    if nodes != 10:
        raise ValueError(f"tetrahedra have 4 or 10 nodes, not {nodes}")
    N = np.empty((q, 10))
    dN = np.empty((q, 10, 3))
    # Corners: N_i = L_i (2 L_i - 1); mid-edge nodes: N_ij = 4 L_i L_j.
    N[:, :4] = L * (2 * L - 1)
    dN[:, :4] = (4 * L - 1)[:, :, None] * _DL_TET[None]
    a, b = TET10_EDGES[:, 0], TET10_EDGES[:, 1]
    N[:, 4:] = 4 * L[:, a] * L[:, b]
    dN[:, 4:] = 4 * (L[:, b, None] * _DL_TET[a][None] + L[:, a, None] * _DL_TET[b][None])
    return N, dN


_DL_TRI = np.array([[-1.0, -1.0], [1.0, 0.0], [0.0, 1.0]])


def triangle_shape(p: np.ndarray, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Shape functions N (q, nodes) and reference derivatives dN/d(xi, eta) (q, nodes, 2)."""
    p = np.atleast_2d(p)
    L = np.column_stack([1.0 - p.sum(axis=1), p])
    q = len(L)
    if nodes == 3:
        return L, np.broadcast_to(_DL_TRI, (q, 3, 2)).copy()
    if nodes != 6:
        raise ValueError(f"triangles have 3 or 6 nodes, not {nodes}")
    N = np.empty((q, 6))
    dN = np.empty((q, 6, 2))
    N[:, :3] = L * (2 * L - 1)
    dN[:, :3] = (4 * L - 1)[:, :, None] * _DL_TRI[None]
    a, b = TRI6_EDGES[:, 0], TRI6_EDGES[:, 1]
    N[:, 3:] = 4 * L[:, a] * L[:, b]
    dN[:, 3:] = 4 * (L[:, b, None] * _DL_TRI[a][None] + L[:, a, None] * _DL_TRI[b][None])
    return N, dN
