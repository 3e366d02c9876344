"""Fused numba kernel: Stable Neo-Hookean energy, element forces and exact element Hessians.

Per integration point (W = weight, G_a = dN_a/dX, F = sum_a x_a (x) G_a, J = det F, C = cof F):
  psi = 1/2 [mu (I_C - 3) + (lam + mu)(J - alpha)^2],        P = mu F + (lam + mu)(J - alpha) C,
  f_a = W P G_a,
  K_ab = W [ mu (G_a . G_b) I + (lam + mu) h_a (x) h_b + (lam + mu)(J - alpha) E(F (G_a x G_b)) ],
with h_a = C G_a and E(v)_ik = eps_ikm v_m. The last term is the tangent's
(lam + mu)(J - alpha) d cof(F)/dF contracted with G_a, G_b (sofa-notes.md: Smith et al. 2018
eq. 41 without log terms), written so that no 9x9 tangent is ever formed. The material law in
softquad.materials.stable_neo_hookean is the reference; tests compare the two.
"""

from __future__ import annotations

import numpy as np

from softquad.fem.kernels import HAVE_NUMBA

if HAVE_NUMBA:  # pragma: no branch
    import numba

    @numba.njit(parallel=True, cache=True)
    def _snh(x, nodes, G, W, mu, lam, order):
        m, Q, nn, _ = G.shape
        alpha = 1.0 + mu / (lam + mu)
        k = lam + mu
        energy = np.zeros(m)
        grad = np.zeros((m, nn, 3)) if order >= 1 else np.zeros((1, 1, 3))
        hess = np.zeros((m, 3 * nn, 3 * nn)) if order >= 2 else np.zeros((1, 1, 1))
        for e in numba.prange(m):
            F = np.empty((3, 3))
            C = np.empty((3, 3))
            h = np.empty((nn, 3))
            for q in range(Q):
                w = W[e, q]
                for i in range(3):
                    for j in range(3):
                        s = 0.0
                        for a in range(nn):
                            s += x[nodes[e, a], i] * G[e, q, a, j]
                        F[i, j] = s
                # cofactor matrix C_ij = d det F / d F_ij
                C[0, 0] = F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]
                C[0, 1] = F[1, 2] * F[2, 0] - F[1, 0] * F[2, 2]
                C[0, 2] = F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]
                C[1, 0] = F[0, 2] * F[2, 1] - F[0, 1] * F[2, 2]
                C[1, 1] = F[0, 0] * F[2, 2] - F[0, 2] * F[2, 0]
                C[1, 2] = F[0, 1] * F[2, 0] - F[0, 0] * F[2, 1]
                C[2, 0] = F[0, 1] * F[1, 2] - F[0, 2] * F[1, 1]
                C[2, 1] = F[0, 2] * F[1, 0] - F[0, 0] * F[1, 2]
                C[2, 2] = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
                J = F[0, 0] * C[0, 0] + F[0, 1] * C[0, 1] + F[0, 2] * C[0, 2]
                Ic = 0.0
                for i in range(3):
                    for j in range(3):
                        Ic += F[i, j] * F[i, j]
                energy[e] += w * 0.5 * (mu * (Ic - 3.0) + k * (J - alpha) ** 2)
                if order < 1:
                    continue
                c = k * (J - alpha)
                for a in range(nn):
                    for i in range(3):
                        s = 0.0
                        for j in range(3):
                            s += (mu * F[i, j] + c * C[i, j]) * G[e, q, a, j]
                        grad[e, a, i] += w * s
                if order < 2:
                    continue
                for a in range(nn):
                    for i in range(3):
                        s = 0.0
                        for j in range(3):
                            s += C[i, j] * G[e, q, a, j]
                        h[a, i] = s
                for a in range(nn):
                    ga0, ga1, ga2 = G[e, q, a, 0], G[e, q, a, 1], G[e, q, a, 2]
                    for b in range(nn):
                        gb0, gb1, gb2 = G[e, q, b, 0], G[e, q, b, 1], G[e, q, b, 2]
                        dot = ga0 * gb0 + ga1 * gb1 + ga2 * gb2
                        # v = F (G_a x G_b)
                        c0 = ga1 * gb2 - ga2 * gb1
                        c1 = ga2 * gb0 - ga0 * gb2
                        c2 = ga0 * gb1 - ga1 * gb0
                        v0 = F[0, 0] * c0 + F[0, 1] * c1 + F[0, 2] * c2
                        v1 = F[1, 0] * c0 + F[1, 1] * c1 + F[1, 2] * c2
                        v2 = F[2, 0] * c0 + F[2, 1] * c1 + F[2, 2] * c2
                        r, s_ = 3 * a, 3 * b
                        for i in range(3):
                            for kk in range(3):
                                hess[e, r + i, s_ + kk] += w * k * h[a, i] * h[b, kk]
                            hess[e, r + i, s_ + i] += w * mu * dot
                        # E(v)_ik = eps_ikm v_m
                        cv = w * c
                        hess[e, r + 0, s_ + 1] += cv * v2
                        hess[e, r + 1, s_ + 0] -= cv * v2
                        hess[e, r + 1, s_ + 2] += cv * v0
                        hess[e, r + 2, s_ + 1] -= cv * v0
                        hess[e, r + 2, s_ + 0] += cv * v1
                        hess[e, r + 0, s_ + 2] -= cv * v1
        return energy, grad, hess


def snh_element_terms(x: np.ndarray, kin, mu: float, lam: float, order: int):
    """(energy per element (m,), element gradients (m, nn, 3), element Hessians (m, 3nn, 3nn)),
    the latter two only up to `order`."""
    return _snh(
        np.ascontiguousarray(x),
        kin.nodes,
        np.ascontiguousarray(kin.grads),
        np.ascontiguousarray(kin.weights),
        float(mu),
        float(lam),
        int(order),
    )


def use_fused_snh(law, order: int, project: bool) -> bool:
    """The fused kernel serves Stable Neo-Hookean energies, forces and exact Hessians; the
    projected (PSD) tangent goes through the material law's analytic eigensystem."""
    from softquad.materials import StableNeoHookean

    return HAVE_NUMBA and type(law) is StableNeoHookean and (order < 2 or not project)
