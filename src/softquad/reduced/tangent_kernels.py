"""Reduced Newton matrices of the sampled elements and wall triangles, in compiled code.

Elastic part (one numba call): H = sum_e B_e^T K_e B_e over the sampled elements (ECSW weights
already in the integration weights W), where K_e is the exact element Hessian of the material
law at one integration point from softquad.fem.law_kernels (the same closed forms as the full
model: Stable Neo-Hookean, and the corotational law with its rotation-variant part from the
analytic eigensystem), and B_e the element's rows of the sampled basis. The Galerkin product is
done in the kernel, element by element (K_e B_e, then the upper triangle of B_e^T (K_e B_e)), so
no (s, nd, nd) or (s, nd, r) arrays are formed. `fixed_rotation` keeps the older cheap spine
tangent (SOFA's R K0 R^T, exact at rest) for comparison.

The pressure part is softquad.reduced.wall_polynomial.
"""

from __future__ import annotations

import numpy as np

from softquad.fem import law_kernels as lk
from softquad.fem.kernels import HAVE_NUMBA

if not HAVE_NUMBA:  # pragma: no cover - numba is a dependency
    raise ImportError("softquad.reduced needs numba")

import numba

from softquad.reduced.kernels import _deformation_gradient, polar_rotation


@numba.njit(cache=True)
def _times_basis(K, B, off, KB):  # pragma: no cover - compiled
    """KB[off:off+nd] = K B[off:off+nd] (nd x r) for one element's (nd, nd) matrix K."""
    nd = K.shape[0]
    r = B.shape[1]
    for i in range(nd):
        t = KB[off + i]
        for j in range(r):
            t[j] = 0.0
        for k in range(nd):
            c = K[i, k]
            b = B[off + k]
            for j in range(r):
                t[j] += c * b[j]


@numba.njit(cache=True)
def _fixed_rotation_point(mu, lam, F, Gq, w, nn, K, h, R):  # pragma: no cover - compiled
    """SOFA's corotational stiffness R K0 R^T at one point (K0 the small-strain tangent):
    K_ab = w [mu (G_a . G_b) I + mu h_b (x) h_a + lam h_a (x) h_b], h = R G (full blocks)."""
    if not polar_rotation(F, R):
        R[:, :] = 0.0
        for i in range(3):
            R[i, i] = 1.0
    for aa in range(nn):
        for i in range(3):
            h[aa, i] = R[i, 0] * Gq[aa, 0] + R[i, 1] * Gq[aa, 1] + R[i, 2] * Gq[aa, 2]
    for aa in range(nn):
        for b in range(nn):
            dot = Gq[aa, 0] * Gq[b, 0] + Gq[aa, 1] * Gq[b, 1] + Gq[aa, 2] * Gq[b, 2]
            for i in range(3):
                for k2 in range(3):
                    K[3 * aa + i, 3 * b + k2] += w * (mu * h[b, i] * h[aa, k2] + lam * h[aa, i] * h[b, k2])
                K[3 * aa + i, 3 * b + i] += w * mu * dot


@numba.njit(cache=True)
def _positions(a, base, rows):  # pragma: no cover - compiled
    q3, r = rows.shape
    x = np.empty((q3 // 3, 3))
    for n in range(q3 // 3):
        for i in range(3):
            s = base[n, i]
            row = rows[3 * n + i]
            for j in range(r):
                s += row[j] * a[j]
            x[n, i] = s
    return x


@numba.njit(cache=True)
def elastic_tangent(
    a,
    base,
    rows,
    snh_nodes,
    snh_G,
    snh_W,
    snh_mu,
    snh_lam,
    cor_nodes,
    cor_G,
    cor_W,
    cor_mu,
    cor_lam,
    D,
    Dt,
    fixed_rotation,
):  # pragma: no cover - compiled
    """Reduced elastic tangent (r, r) of the sampled Stable Neo-Hookean and corotational
    elements at x = base + rows a (module doc); exact for both laws unless fixed_rotation.

    D (9 s Q, r): dF/da of every sampled integration point (deformation_gradient_rows), Dt = D^T
    (contiguous). The point's material tangent C (9 x 9) is law_kernels' element Hessian of a
    three-"node" element with gradients G_a = e_a (then K[3a+i, 3b+k] = w dP_ia/dF_kb), so
    H = sum_points D_p^T C_p D_p = Dt (C D): per point a 9 x 9 by 9 x r product, then one GEMM."""
    r = rows.shape[1]
    x = _positions(a, base, rows)
    F = np.empty((3, 3))
    P = np.empty((3, 3))
    R = np.empty((3, 3))
    eye = np.eye(3)
    sc = lk.make_scratch(3)
    C = np.empty((9, 9))
    h = np.empty((3, 3))
    CD = np.empty_like(D)
    off = 0
    for block in range(2):
        nodes = snh_nodes if block == 0 else cor_nodes
        G = snh_G if block == 0 else cor_G
        W = snh_W if block == 0 else cor_W
        m, Q = W.shape
        for e in range(m):
            for qq in range(Q):
                _deformation_gradient(x, nodes, G, e, qq, F)
                w = W[e, qq]
                C[:, :] = 0.0
                if block == 0:
                    lk.point(0, snh_mu[e], snh_lam[e], F, eye, w, 3, 2, 0, P, C, sc)  # SNH exact
                elif fixed_rotation:
                    _fixed_rotation_point(cor_mu[e], cor_lam[e], F, eye, w, 3, C, h, R)
                else:
                    lk.point(2, cor_mu[e], cor_lam[e], F, eye, w, 3, 2, 0, P, C, sc)  # COROT exact
                if block == 0 or not fixed_rotation:  # law_kernels fills the upper block triangle
                    for i in range(9):
                        for j in range(i + 1, 9):
                            C[j, i] = C[i, j]
                _times_basis(C, D, off, CD)
                off += 9
    if off == 0:
        return np.zeros((r, r))
    H = np.dot(Dt, CD)  # BLAS GEMM
    return 0.5 * (H + H.T)


def deformation_gradient_rows(rows: np.ndarray, nodes: np.ndarray, grads: np.ndarray) -> np.ndarray:
    """dF/da (9 m Q, r) of m elements' integration points: row 9 (e Q + q) + 3 j + i is
    dF_ij/da = sum_n G[e, q, n, j] rows[3 nodes[e, n] + i] (the order of elastic_tangent's C)."""
    r = rows.shape[1]
    Bn = rows.reshape(-1, 3, r)[nodes]  # (m, nn, 3, r)
    D = np.einsum("eqnj,enir->eqjir", grads, Bn)
    return np.ascontiguousarray(D.reshape(-1, r))
