"""Gradient-only element kernels (order 0 and 1): energies and forces, the hot path of a time step.

Of the ~9 evaluations of a converged paper-arm step, all but about one are gradient-only
(the chord iterations of solvers.newton need no Hessian), so this path gets its own kernel:
one loop body per element with the deformation gradient, the law's stress (softquad.fem.
point_stress, on tuples), the nodal forces and the scatter into the reduced gradient all in
it, and no call that passes arrays (such calls measured dearer than their arithmetic;
point_stress has the measurement). The values are bit for bit those of the Hessian
kernels' path (softquad.fem.elastic._element with law_kernels), which the tests check: both
take psi and P from point_stress and form F and the forces by the same sums in the same order.

  E_e = sum_q W psi(F_q),   g_e[a] = sum_q W P(F_q) G_a,   F_q = sum_a x_a (x) G_a.
"""

from __future__ import annotations

import numpy as np

from softquad.fem import law_kernels as lk
from softquad.fem import point_stress as ps
from softquad.fem.kernels import HAVE_NUMBA, literally

__all__ = ["gradients"]


def _gradients(code, order, to_csr, mu, lam, x, nodes, G, W, elements, E, g_out,
               rptr, rw, tie_slot, vdof, rdof, rsrc, grad):  # fmt: skip
    """Energies E[k] of elements[k] (to_csr: of every element, in mesh order) and, with
    order 1, their gradients: into g_out[k] (nn, 3), or (to_csr) added to the reduced
    gradient `grad` through the block's maps (softquad.fem.csr_map, as scatter.scatter_vectors)."""
    literally(code)
    literally(order)
    literally(to_csr)
    nn = nodes.shape[1]
    nd = 3 * nn
    g = np.empty(nd)
    Fa = np.empty(9)
    # The SVD fallback of the corotational law (law_kernels), on arrays:
    Farr = np.empty((3, 3))
    Parr = np.empty((3, 3))
    sc = lk.make_scratch(nn)
    count = nodes.shape[0] if to_csr else len(elements)
    for k in range(count):
        e = k if to_csr else elements[k]
        for r in range(nd):
            g[r] = 0.0
        energy = 0.0
        for q in range(G.shape[1]):
            w = W[e, q]
            for i in range(3):
                for j in range(3):
                    s = 0.0
                    for a in range(nn):
                        s += x[nodes[e, a], i] * G[e, q, a, j]
                    Fa[3 * i + j] = s
            F = (Fa[0], Fa[1], Fa[2], Fa[3], Fa[4], Fa[5], Fa[6], Fa[7], Fa[8])
            if code == lk.COROT:
                ok, psi, P = ps.corotational(mu, lam, F)
                if not ok:  # inverted or not converged: the SVD form (law_kernels)
                    for i in range(3):
                        for j in range(3):
                            Farr[i, j] = F[3 * i + j]
                    psi = lk.corotational_svd(mu, lam, Farr, sc[1], sc[2], sc[3], Parr)
                    P = (
                        Parr[0, 0], Parr[0, 1], Parr[0, 2], Parr[1, 0], Parr[1, 1], Parr[1, 2],
                        Parr[2, 0], Parr[2, 1], Parr[2, 2],
                    )  # fmt: skip
            else:
                psi, P = ps.energy_stress(code, mu, lam, F)
            energy += w * psi
            if order >= 1:
                for a in range(nn):
                    g0, g1, g2 = G[e, q, a, 0], G[e, q, a, 1], G[e, q, a, 2]
                    g[3 * a] += w * (P[0] * g0 + P[1] * g1 + P[2] * g2)
                    g[3 * a + 1] += w * (P[3] * g0 + P[4] * g1 + P[5] * g2)
                    g[3 * a + 2] += w * (P[6] * g0 + P[7] * g1 + P[8] * g2)
        E[k] = energy
        if order >= 1 and to_csr:
            # fem.scatter's vector scatter, written out (its docstring says why).
            if tie_slot[e] < 0:
                for r in range(nd):
                    d = vdof[e, r]
                    if d >= 0:
                        grad[d] += g[r]
            else:
                for a in range(rptr[e * nd], rptr[e * nd + nd]):
                    grad[rdof[a]] += rw[a] * g[rsrc[a]]
        elif order >= 1:
            for a in range(nn):
                for i in range(3):
                    g_out[k, a, i] = g[3 * a + i]


if HAVE_NUMBA:  # pragma: no branch
    import numba

    _gradients = numba.njit(cache=True, nogil=True, error_model="numpy")(_gradients)

#: The entry point (literal code, order and to_csr: see softquad.fem.elastic._entries).
gradients = _gradients
