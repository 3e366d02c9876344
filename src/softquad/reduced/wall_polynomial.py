"""Cavity volumes of the reduced model as exact cubic polynomials of the reduced coordinates.

A wall triangle's volume share V_t = 1/3 sum_q w_q x.(x_xi x x_eta) (softquad.physics.pressure)
is trilinear in the nodal positions for any triangle order, and x = X + c + V a is affine in a,
so a cavity's (weighted) volume is a cubic polynomial in a, exactly:
    V_c(a) = v0_c + g0_c . a + 1/2 a^T H0_c a + 1/6 T_c[a, a, a],
with v0, g0, H0 its value, gradient and Hessian at a = 0 and T_c (r, r, r) its constant,
symmetric third derivative. Writing det[X, Xs, Xt] with affine columns X = X0 + U a,
Xs = S0 + S a, Xt = E0 + E a (U = sum_a N_a B_a etc., B_a the node's basis rows):
    d2 det / da_i da_j |0 = M_ij + M_ji,  M_ij = det[U_i, S_j, E0] + det[U_i, S0, E_j] + det[X0, S_i, E_j],
    T_ijk = sum over the 6 orders of (i, j, k) of D_ijk,  D_ijk = det[U_i, S_j, E_k].
Uses: the pressure stiffness of the sampled walls (ECSW weights xi),
H_p(a) = -sum_c p_c (H0_c + T_c a), r^3 c flops instead of the triangle Hessians and their
Galerkin products; and all cavity volumes for the outputs (weights 1), O(c r^3) instead of
reconstructing every wall node.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


def _det_columns(u: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """det[u, v, w] = u . (v x w) over the leading axes, (..., 3) each."""
    return np.einsum("...a,...a->...", u, np.cross(v, w))


@dataclass(frozen=True)
class WallPolynomial:
    """Per cavity: v0 (c,), g0 (c, r), H0 (c, r, r) and T (c r r, r) (module doc)."""

    v0: np.ndarray
    g0: np.ndarray
    H0: np.ndarray
    T: np.ndarray

    @classmethod
    def build(
        cls,
        base: np.ndarray,
        rows: np.ndarray,
        tri: np.ndarray,
        N: np.ndarray,
        dxi: np.ndarray,
        deta: np.ndarray,
        qw: np.ndarray,
        xi: np.ndarray,
        cavity: np.ndarray,
        n_cavities: int,
    ) -> WallPolynomial:
        """base (q, 3), rows (3q, r): positions at a = 0 and basis rows of the nodes; tri (k, nt)
        node ids into them; N, dxi, deta (Q, nt) and qw (Q,) the triangle quadrature; xi (k,)
        triangle weights (ECSW, or ones); cavity (k,) each triangle's cavity."""
        r = rows.shape[1]
        B = rows.reshape(-1, 3, r)[tri]  # (k, nt, 3, r)
        Xn = base[tri]  # (k, nt, 3)
        # Per triangle and point: the affine columns of det[X, X_xi, X_eta].
        U, S, E = (np.einsum("qa,kair->kqir", M, B) for M in (N, dxi, deta))
        X0, S0, E0 = (np.einsum("qa,kai->kqi", M, Xn) for M in (N, dxi, deta))
        w = xi[:, None] * qw[None, :] / 3.0  # (k, Q)
        v0 = np.zeros(n_cavities)
        g0 = np.zeros((n_cavities, r))
        H0 = np.zeros((n_cavities, r, r))
        T = np.zeros((n_cavities, r, r, r))
        for c in range(n_cavities):
            sel = cavity == c
            if not np.any(sel):
                continue
            u, s, e, x0, s0, e0 = (A[sel].reshape(-1, *A.shape[2:]) for A in (U, S, E, X0, S0, E0))
            wc = w[sel].reshape(-1)  # (K,) one row per triangle point
            v0[c] = wc @ _det_columns(x0, s0, e0)
            # d det / da_i = det[U_i, S0, E0] + det[X0, S_i, E0] + det[X0, S0, E_i]
            g0[c] = wc @ (
                np.einsum("kai,ka->ki", u, np.cross(s0, e0))
                + np.einsum("kai,ka->ki", s, np.cross(e0, x0))
                + np.einsum("kai,ka->ki", e, np.cross(x0, s0))
            )
            uw = u * wc[:, None, None]
            se0 = np.cross(s, e0[..., None], axis=1)  # S_j x E0, (K, 3, r)
            s0e = np.cross(s0[..., None], e, axis=1)  # S0 x E_j
            ex0 = np.cross(e, x0[..., None], axis=1)  # E_j x X0 (det[X0, S_i, E_j] = S_i . (E_j x X0))
            M = np.einsum("kai,kaj->ij", uw, se0 + s0e) + np.einsum("kai,kaj->ij", s * wc[:, None, None], ex0)
            H0[c] = M + M.T
            # D_ijl = sum_K w U_i . (S_j x E_l): one GEMM over (K 3) rows.
            SxE = np.cross(s[:, :, :, None], e[:, :, None, :], axis=1)  # (K, 3, r, r)
            D = (uw.reshape(-1, r).T @ SxE.reshape(-1, r * r)).reshape(r, r, r)
            T[c] = D + D.transpose(0, 2, 1) + D.transpose(1, 0, 2) + D.transpose(1, 2, 0)
            T[c] += D.transpose(2, 0, 1) + D.transpose(2, 1, 0)
        return cls(v0, g0, np.ascontiguousarray(H0), np.ascontiguousarray(T.reshape(n_cavities * r * r, r)))

    def stiffness(self, a: np.ndarray, pressures: np.ndarray) -> np.ndarray:
        """The pressure stiffness -sum_c p_c (H0_c + T_c a) (r, r) (pressures in Pa)."""
        return wall_stiffness(
            np.ascontiguousarray(a, dtype=float), np.asarray(pressures, dtype=float), self.H0, self.T
        )

    def load(self, a: np.ndarray, pressures: np.ndarray) -> np.ndarray:
        """The pressure load sum_c p_c dV_c/da (r,) = sum_c p_c (g0_c + H0_c a + T_c[a, a] / 2), N."""
        return wall_load(
            np.ascontiguousarray(a, dtype=float), np.asarray(pressures, float), self.g0, self.H0, self.T
        )

    def volumes(self, a: np.ndarray) -> np.ndarray:
        """V_c(a) (c,), m^3 (with weights one: the cavity volumes)."""
        return wall_volumes(np.ascontiguousarray(a, dtype=float), self.v0, self.g0, self.H0, self.T)


@numba.njit(cache=True)
def wall_stiffness(a, pressures, H0, T):  # pragma: no cover - compiled
    """-sum_c p_c (H0_c + T_c a) (WallPolynomial: H0 (c, r, r), T (c r r, r))."""
    c, r = H0.shape[0], H0.shape[1]
    Ta = np.dot(T, a)  # BLAS gemv, (c r r,)
    H = np.zeros((r, r))
    for k in range(c):
        p = pressures[k]
        if p == 0.0:
            continue
        for i in range(r):
            for j in range(r):
                H[i, j] -= p * (H0[k, i, j] + Ta[(k * r + i) * r + j])
    return H


@numba.njit(cache=True)
def wall_volumes(a, v0, g0, H0, T):  # pragma: no cover - compiled
    """v0 + g0 a + 1/2 a H0 a + 1/6 T[a, a, a] per cavity (Horner-like: (H0 + T a / 3) a / 2)."""
    c, r = H0.shape[0], H0.shape[1]
    Ta = np.dot(T, a)
    out = np.empty(c)
    for k in range(c):
        s = 0.0
        for i in range(r):
            t = 0.0
            for j in range(r):
                t += (H0[k, i, j] + Ta[(k * r + i) * r + j] / 3.0) * a[j]
            s += (g0[k, i] + 0.5 * t) * a[i]
        out[k] = v0[k] + s
    return out


@numba.njit(cache=True)
def wall_load(a, pressures, g0, H0, T):  # pragma: no cover - compiled
    """sum_c p_c (g0_c + (H0_c + T_c a / 2) a)."""
    c, r = H0.shape[0], H0.shape[1]
    Ta = np.dot(T, a)
    out = np.zeros(r)
    for k in range(c):
        p = pressures[k]
        if p == 0.0:
            continue
        for i in range(r):
            t = g0[k, i]
            for j in range(r):
                t += (H0[k, i, j] + 0.5 * Ta[(k * r + i) * r + j]) * a[j]
            out[i] += p * t
    return out
