"""Material laws at one integration point, for the fused numba element kernels.

Each function mirrors a law of softquad.materials (the reference, which the tests compare
against): energy density psi(F), PK1 stress P(F) and the element-Hessian contribution
  K[3a+i, 3b+k] += w sum_{j,l} G_aj dP_ij/dF_kl G_bl           (b >= a; mirrored later)
in closed form, without forming the 9x9 tangent. The analytic eigensystem (Smith, de Goes, Kim
2019, sec. 3-4; Smith et al. 2018, sec. 4.6) enters as rank-one terms: with the
rotation-variant SVD F = U diag(s) V^T the 9 orthonormal eigenmatrices are U diag(z) V^T (z an
eigenvector of d2psi/ds2) and (u_i v_j^T -/+ u_j v_i^T)/sqrt 2 (twist / flip), so
  C = sum_e lambda_e vec(Q_e) vec(Q_e)^T,  C_projected = C - sum_e min(lambda_e, 0) vec(Q_e) vec(Q_e)^T,
and each term adds w lambda (Q_e G_a)(Q_e G_b)^T to K. Only the negative modes are touched
(usually 0-3 of 9), so a projected Hessian costs little more than the exact one.

Law codes: SNH Stable Neo-Hookean, NH Neo-Hookean, COROT corotational, LINEAR small strain.
"""

from __future__ import annotations

import math

import numpy as np

from softquad.fem import point_stress as ps
from softquad.fem.kernels import HAVE_NUMBA, literally
from softquad.fem.point_stress import COROT, LINEAR, NH, SNH
from softquad.fem.svd3 import svd3, sym_eig3

__all__ = ["COROT", "LINEAR", "NH", "SNH", "corotational_svd", "det_cof", "make_scratch", "point"]

#: Floor of s_i + s_j in the corotational twist eigenvalue (materials.corotational).
TWIST_FLOOR = 1e-12
_R2 = 1.0 / math.sqrt(2.0)


def _det_cof(F, Cof):
    """Cofactor matrix (d det F / dF) into Cof; returns det F."""
    Cof[0, 0] = F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]
    Cof[0, 1] = F[1, 2] * F[2, 0] - F[1, 0] * F[2, 2]
    Cof[0, 2] = F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]
    Cof[1, 0] = F[0, 2] * F[2, 1] - F[0, 1] * F[2, 2]
    Cof[1, 1] = F[0, 0] * F[2, 2] - F[0, 2] * F[2, 0]
    Cof[1, 2] = F[0, 1] * F[2, 0] - F[0, 0] * F[2, 1]
    Cof[2, 0] = F[0, 1] * F[1, 2] - F[0, 2] * F[1, 1]
    Cof[2, 1] = F[0, 2] * F[1, 0] - F[0, 0] * F[1, 2]
    Cof[2, 2] = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
    return F[0, 0] * Cof[0, 0] + F[0, 1] * Cof[0, 1] + F[0, 2] * Cof[0, 2]


def _corotational_svd(mu, lam, F, U, s, V, P):
    """Corotational psi, and P into P, in the SVD form (materials.corotational): with the
    rotation-variant SVD F = U diag(s) V^T (computed here into U, s, V), R = U V^T,
    psi = mu sum (s_i - 1)^2 + lam/2 (sum s_i - 3)^2, P = 2 mu (F - R) + lam (sum s_i - 3) R.
    The fallback of point_stress.corotational where the polar iteration does not serve
    (an inverted F)."""
    svd3(F, U, s, V)
    tr = s[0] + s[1] + s[2]
    c = lam * (tr - 3.0) - 2.0 * mu
    for i in range(3):
        for j in range(3):
            R = U[i, 0] * V[j, 0] + U[i, 1] * V[j, 1] + U[i, 2] * V[j, 2]
            P[i, j] = 2.0 * mu * F[i, j] + c * R
    return mu * ((s[0] - 1.0) ** 2 + (s[1] - 1.0) ** 2 + (s[2] - 1.0) ** 2) + 0.5 * lam * (tr - 3.0) ** 2


def _eigenvalues(code, mu, lam, s, ev, Hs):
    """SNH and NH: twist (ev[3:6]) and flip (ev[6:9]) eigenvalues for the pairs (1,2), (2,0),
    (0,1), and d2psi/ds2 into Hs (materials.*.eigensystem)."""
    literally(code)
    if code == SNH:
        kap = lam + mu
        alpha = 1.0 + mu / kap
        J = s[0] * s[1] * s[2]
        c = kap * (J - alpha)
        off = kap * (2.0 * J - alpha)
        for k in range(3):
            i, j = (k + 1) % 3, (k + 2) % 3
            ev[3 + k] = mu + c * s[k]
            ev[6 + k] = mu - c * s[k]
            Hs[k, k] = mu + kap * (s[i] * s[j]) ** 2
            Hs[i, j] = off * s[k]
            Hs[j, i] = off * s[k]
    elif code == NH:
        J = s[0] * s[1] * s[2]
        if not J > 0.0:
            for k in range(9):
                ev[k] = np.nan
            for i in range(3):
                for j in range(3):
                    Hs[i, j] = np.nan
            return
        c = lam * math.log(J) - mu
        for k in range(3):
            i, j = (k + 1) % 3, (k + 2) % 3
            inv_pair = 1.0 / (s[i] * s[j])
            ev[3 + k] = mu + c * inv_pair
            ev[6 + k] = mu - c * inv_pair
            Hs[k, k] = mu + (lam - c) / (s[k] * s[k])
            Hs[i, j] = lam * inv_pair
            Hs[j, i] = lam * inv_pair


def _add_modes(K, G, w, nn, U, V, Z, coef, gv, d):
    """K[a, b] += w sum_e coef_e (Q_e G_a)(Q_e G_b)^T (b >= a) over the eigenmatrices Q_e
    (module docstring) with coef_e != 0: a rank-one update per mode (gv, d: (nn, 3) scratch).

    With gv[a] = V^T G_a: scaling Q_e G_a = U (z_e o gv[a]); twist / flip of the pair (i, j):
    Q_e G_a = (u_i gv[a, j] -/+ u_j gv[a, i]) / sqrt 2.
    """
    for a in range(nn):
        for m in range(3):
            gv[a, m] = V[0, m] * G[a, 0] + V[1, m] * G[a, 1] + V[2, m] * G[a, 2]
    for e in range(9):
        c = coef[e]
        if c == 0.0:
            continue
        for a in range(nn):
            if e < 3:
                t0 = Z[0, e] * gv[a, 0]
                t1 = Z[1, e] * gv[a, 1]
                t2 = Z[2, e] * gv[a, 2]
                for r in range(3):
                    d[a, r] = U[r, 0] * t0 + U[r, 1] * t1 + U[r, 2] * t2
            else:
                k = (e - 3) % 3
                i, j = (k + 1) % 3, (k + 2) % 3
                sign = -1.0 if e < 6 else 1.0
                p, q = _R2 * gv[a, j], sign * _R2 * gv[a, i]
                for r in range(3):
                    d[a, r] = U[r, i] * p + U[r, j] * q
        wc = w * c
        for a in range(nn):
            for b in range(a, nn):
                for i in range(3):
                    di = wc * d[a, i]
                    for k in range(3):
                        K[3 * a + i, 3 * b + k] += di * d[b, k]


def _add_corotational(mu, lam, U, s, V, G, w, nn, K, h, project, ev, coef, Z, gv, d):
    """Corotational element Hessian. From the eigensystem (materials.corotational: flip 2 mu,
    d2psi/ds2 = 2 mu I + lam 1 1^T, twist t_k), and since the 9 eigenmatrices are orthonormal,
      C = 2 mu I_9 + lam vec(R) vec(R)^T + sum_k (t_k - 2 mu) vec(T_k) vec(T_k)^T,  R = U V^T,
    so K_ab = w [2 mu (G_a.G_b) I + lam (R G_a)(R G_b)^T] + twist rank-one terms; the
    projection clamps t_k at 0 (the other eigenvalues are positive for valid mu, lam)."""
    for a in range(nn):
        for i in range(3):
            acc = 0.0
            for j in range(3):
                acc += (U[i, 0] * V[j, 0] + U[i, 1] * V[j, 1] + U[i, 2] * V[j, 2]) * G[a, j]
            h[a, i] = acc
    for a in range(nn):
        for b in range(a, nn):
            dot = G[a, 0] * G[b, 0] + G[a, 1] * G[b, 1] + G[a, 2] * G[b, 2]
            for i in range(3):
                for k in range(3):
                    K[3 * a + i, 3 * b + k] += w * lam * h[a, i] * h[b, k]
                K[3 * a + i, 3 * b + i] += w * 2.0 * mu * dot
    tr = s[0] + s[1] + s[2]
    for e in range(9):
        coef[e] = 0.0
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        t = 2.0 * mu + (2.0 * lam * (tr - 3.0) - 4.0 * mu) / max(s[i] + s[j], TWIST_FLOOR)
        if project:
            t = max(t, 0.0)
        coef[3 + k] = t - 2.0 * mu
    _add_modes(K, G, w, nn, U, V, Z, coef, gv, d)


def _remove_negative_modes(K, G, w, nn, U, V, Z, ev, Hs, coef, gv, d):
    """PSD projection of an exact element Hessian: subtract the modes with negative
    eigenvalues, sum_e min(lambda_e, 0) q_e q_e^T (Smith et al. 2018, sec. 4.6)."""
    sym_eig3(Hs, ev[0:3], Z)
    for e in range(9):
        coef[e] = -min(ev[e], 0.0) if ev[e] == ev[e] else 0.0  # NaN (NH at J <= 0): K is NaN already
    _add_modes(K, G, w, nn, U, V, Z, coef, gv, d)


def _add_closed_form(code, mu, lam, F, J, Cof, G, w, nn, K, h):
    """Exact element Hessian without a 9x9 tangent (h: (nn, 3) scratch); SNH, NH, LINEAR.

    SNH (sofa-notes.md; Smith 2018 eq. 41 without log terms), h_a = cof(F) G_a:
      K_ab = w [mu (G_a.G_b) I + (lam+mu) h_a h_b^T + (lam+mu)(J - alpha) E(F (G_a x G_b))],
      E(v)_ik = eps_ikm v_m.
    NH (dG_ij/dF_kl = -G_il G_kj, G = F^-T), h_a = F^-T G_a, c = lam ln J - mu:
      K_ab = w [mu (G_a.G_b) I + lam h_a h_b^T - c h_b h_a^T].
    LINEAR: K_ab = w [mu ((G_a.G_b) I + G_b G_a^T) + lam G_a G_b^T].
    """
    literally(code)
    if code == NH and not J > 0.0:
        for r in range(3 * nn):
            for c in range(3 * nn):
                K[r, c] = np.nan
        return
    sc = 1.0
    if code == NH:
        sc = 1.0 / J
    for a in range(nn):
        for i in range(3):
            h[a, i] = sc * (Cof[i, 0] * G[a, 0] + Cof[i, 1] * G[a, 1] + Cof[i, 2] * G[a, 2])
    kap = lam + mu
    cj = 0.0
    cn = 0.0
    if code == SNH:
        cj = w * kap * (J - (1.0 + mu / kap))
    elif code == NH:
        cn = w * (lam * math.log(J) - mu)
    for a in range(nn):
        ga0, ga1, ga2 = G[a, 0], G[a, 1], G[a, 2]
        for b in range(a, nn):
            gb0, gb1, gb2 = G[b, 0], G[b, 1], G[b, 2]
            dot = ga0 * gb0 + ga1 * gb1 + ga2 * gb2
            r, q = 3 * a, 3 * b
            if code == LINEAR:
                for i in range(3):
                    for k in range(3):
                        K[r + i, q + k] += w * (mu * G[b, i] * G[a, k] + lam * G[a, i] * G[b, k])
                    K[r + i, q + i] += w * mu * dot
                continue
            for i in range(3):
                K[r + i, q + i] += w * mu * dot
            if code == SNH:
                for i in range(3):
                    for k in range(3):
                        K[r + i, q + k] += w * kap * h[a, i] * h[b, k]
                c0 = ga1 * gb2 - ga2 * gb1
                c1 = ga2 * gb0 - ga0 * gb2
                c2 = ga0 * gb1 - ga1 * gb0
                v0 = F[0, 0] * c0 + F[0, 1] * c1 + F[0, 2] * c2
                v1 = F[1, 0] * c0 + F[1, 1] * c1 + F[1, 2] * c2
                v2 = F[2, 0] * c0 + F[2, 1] * c1 + F[2, 2] * c2
                K[r + 0, q + 1] += cj * v2
                K[r + 1, q + 0] -= cj * v2
                K[r + 1, q + 2] += cj * v0
                K[r + 2, q + 1] -= cj * v0
                K[r + 2, q + 0] += cj * v1
                K[r + 0, q + 2] -= cj * v1
            else:  # NH
                for i in range(3):
                    for k in range(3):
                        K[r + i, q + k] += w * lam * h[a, i] * h[b, k] - cn * h[b, i] * h[a, k]


def _point(code, mu, lam, F, G, w, nn, order, project, P, K, sc):
    """One integration point: returns w psi, sets P, and adds the point's Hessian to K (upper
    block triangle): closed forms, plus rank-one eigenmode terms for the corotational twist
    and for every projection. code, order and project are compile-time literals in the
    callers (numba.literally), so each variant compiles one law's branch only."""
    literally(code)
    literally(order)
    literally(project)
    Cof, U, s, V, ev, Hs, Z, coef, h, gv, d = sc
    J = _det_cof(F, Cof)
    # psi and P from point_stress, as in the gradient-only kernels (fem.gradient_kernels): a
    # gradient is the same bit for bit whether or not the Hessian is assembled with it.
    Ft = (F[0, 0], F[0, 1], F[0, 2], F[1, 0], F[1, 1], F[1, 2], F[2, 0], F[2, 1], F[2, 2])
    if code == COROT:
        ok, psi, Pt = ps.corotational(mu, lam, Ft)
        if ok:
            _set_matrix(Pt, P)
        else:
            psi = _corotational_svd(mu, lam, F, U, s, V, P)
        if order >= 2:  # the SVD serves the Hessian's eigenmodes
            svd3(F, U, s, V)
            _add_corotational(mu, lam, U, s, V, G, w, nn, K, h, project == 1, ev, coef, Z, gv, d)
        return w * psi
    psi, Pt = ps.energy_stress(code, mu, lam, Ft)
    _set_matrix(Pt, P)
    if order >= 2:
        _add_closed_form(code, mu, lam, F, J, Cof, G, w, nn, K, h)
        if project == 1 and code != LINEAR:
            svd3(F, U, s, V)
            _eigenvalues(code, mu, lam, s, ev, Hs)
            _remove_negative_modes(K, G, w, nn, U, V, Z, ev, Hs, coef, gv, d)
    return w * psi


def _set_matrix(T, M):
    """M[i, j] = T[3 i + j] (a row-major 9-tuple into a 3x3 array)."""
    M[0, 0], M[0, 1], M[0, 2] = T[0], T[1], T[2]
    M[1, 0], M[1, 1], M[1, 2] = T[3], T[4], T[5]
    M[2, 0], M[2, 1], M[2, 2] = T[6], T[7], T[8]


def make_scratch(nn: int):
    """Scratch arrays of _point (allocated once per kernel call)."""
    return (
        np.empty((3, 3)),  # Cof
        np.empty((3, 3)),  # U
        np.empty(3),  # s
        np.empty((3, 3)),  # V
        np.empty(9),  # eigenvalues
        np.empty((3, 3)),  # d2psi/ds2
        np.empty((3, 3)),  # its eigenvectors
        np.empty(9),  # mode coefficients
        np.empty((nn, 3)),  # h
        np.empty((nn, 3)),  # V^T G
        np.empty((nn, 3)),  # Q_e G
    )


if HAVE_NUMBA:  # pragma: no branch
    import numba

    # Specialised per literal law code / order / projection (numba.literally prunes the other
    # branches). Not inlined at the numba IR level: that measured ~8x longer compilation
    # (about 40 s per variant on this machine).
    _jit = numba.njit(cache=True, error_model="numpy")
    # Rebind the module names: the jitted functions resolve each other through these globals.
    _det_cof = _jit(_det_cof)
    _corotational_svd = _jit(_corotational_svd)
    _set_matrix = _jit(_set_matrix)
    _eigenvalues = _jit(_eigenvalues)
    _add_closed_form = _jit(_add_closed_form)
    # The rank-one mode updates stay separate functions (compiled once, not per variant).
    _add_modes = numba.njit(cache=True, error_model="numpy")(_add_modes)
    _add_corotational = numba.njit(cache=True, error_model="numpy")(_add_corotational)
    _remove_negative_modes = numba.njit(cache=True, error_model="numpy")(_remove_negative_modes)
    _point = _jit(_point)
    make_scratch = numba.njit(cache=True)(make_scratch)

#: Public entry points (compiled where numba is available).
point = _point
det_cof = _det_cof
corotational_svd = _corotational_svd
