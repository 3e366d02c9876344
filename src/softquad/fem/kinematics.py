"""Reference-configuration kinematics of tetrahedral elements, vectorised over elements.

For every element e and integration point q we precompute
  G[e, q, a, :] = dN_a/dX   (gradients w.r.t. material coordinates), and
  W[e, q]      = w_q |det dX/dxi|   (the integration weight in the reference configuration),
so that  F = sum_a x_a (x) G_a,  E = sum_q W psi(F),  f_a = -sum_q W P G_a.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softquad.errors import MeshError
from softquad.fem.quadrature import tet_rule
from softquad.fem.shape import tet_shape


@dataclass(frozen=True)
class ElementKinematics:
    """Precomputed gradients and weights of one block of elements."""

    nodes: np.ndarray  # (m, nn) global node indices
    grads: np.ndarray  # (m, Q, nn, 3) dN/dX
    weights: np.ndarray  # (m, Q) w |det J|
    shape_values: np.ndarray  # (Q, nn) N at the integration points

    @property
    def n_elements(self) -> int:
        return len(self.nodes)

    @property
    def nodes_per_element(self) -> int:
        return self.nodes.shape[1]

    @property
    def rest_volumes(self) -> np.ndarray:
        return self.weights.sum(axis=1)


def stiffness_quadrature_degree(nodes_per_element: int) -> int:
    # Gradients of quadratic shape functions are linear: a degree-2 rule integrates the
    # small-strain stiffness of a straight-sided tet10 exactly; tet4 needs one point.
    return 1 if nodes_per_element == 4 else 2


def element_kinematics(
    points: np.ndarray, elements: np.ndarray, degree: int | None = None, element_ids=None
) -> ElementKinematics:
    """Precompute dN/dX and weights; raise MeshError on inverted or degenerate elements."""
    nn = elements.shape[1]
    if degree is None:
        degree = stiffness_quadrature_degree(nn)
    qp, qw = tet_rule(degree)
    N, dN = tet_shape(qp, nn)  # (Q, nn), (Q, nn, 3)
    X = points[elements]  # (m, nn, 3)
    # J[e,q] = dX/dxi = sum_a X_a (x) dN_a/dxi   (3x3)
    J = np.einsum("eai,qaj->eqij", X, dN)
    detJ = np.linalg.det(J)
    scale = np.abs(detJ).max() if detJ.size else 1.0
    bad = detJ <= 1e-12 * scale
    if np.any(bad):
        ids = np.flatnonzero(bad.any(axis=1))
        if element_ids is not None:
            ids = np.asarray(element_ids)[ids]
        raise MeshError(
            f"{len(ids)} element(s) are inverted or degenerate in the reference configuration "
            f"(det J <= 0 at an integration point), e.g. elements {ids[:10].tolist()}; "
            "re-mesh, or load the mesh with softquad.mesh.read_mesh(..., fix_orientation=True)"
        )
    Jinv = np.linalg.inv(J)
    # dN/dX = dN/dxi J^-1
    G = np.einsum("qak,eqkj->eqaj", dN, Jinv)
    W = qw[None, :] * detJ
    return ElementKinematics(nodes=np.ascontiguousarray(elements), grads=G, weights=W, shape_values=N)


def deformation_gradients(x: np.ndarray, kin: ElementKinematics) -> np.ndarray:
    """F[e, q] = sum_a x_a (x) G_a  -> (m, Q, 3, 3)."""
    xe = x[kin.nodes]
    return np.einsum("eai,eqaj->eqij", xe, kin.grads)


def nodal_forces(P: np.ndarray, kin: ElementKinematics) -> np.ndarray:
    """Element gradient of the elastic energy: g[e, a, i] = sum_q W P_ij G_aj -> (m, nn, 3)."""
    return np.einsum("eq,eqij,eqaj->eai", kin.weights, P, kin.grads)


def element_hessians(C: np.ndarray, kin: ElementKinematics) -> np.ndarray:
    """K[e, (a,i), (b,k)] = sum_q W G_aj C[(i,j),(k,l)] G_bl  -> (m, 3nn, 3nn).

    C is d vec(P)/d vec(F) with row-major vec (index 3 i + j <-> F_ij), shape (m, Q, 9, 9).
    Uses the fused numba kernel when available (softquad.fem.kernels).
    """
    from softquad.fem import kernels

    if kernels.HAVE_NUMBA:
        return kernels.element_hessians_fused(C, kin.grads, kin.weights)
    return element_hessians_numpy(C, kin)


def element_hessians_numpy(C: np.ndarray, kin: ElementKinematics) -> np.ndarray:
    """NumPy (einsum) version of element_hessians: the reference for the numba kernel."""
    m, Q, nn, _ = kin.grads.shape
    K = np.zeros((m, nn, 3, nn, 3))
    for q in range(Q):
        Cq = C[:, q].reshape(m, 3, 3, 3, 3) * kin.weights[:, q, None, None, None, None]
        Gq = kin.grads[:, q]  # (m, nn, 3)
        # T[e, i, j, b, k] = sum_l C[e,i,j,k,l] G[e,b,l]
        T = np.einsum("eijkl,ebl->eijbk", Cq, Gq)
        K += np.einsum("eaj,eijbk->eaibk", Gq, T)
    return K.reshape(m, 3 * nn, 3 * nn)


def element_dofs(nodes: np.ndarray) -> np.ndarray:
    """(m, nn) node indices -> (m, 3 nn) DOF indices, DOF = 3 node + component."""
    return (3 * nodes[:, :, None] + np.arange(3)).reshape(len(nodes), -1)
