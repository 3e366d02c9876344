"""Compiled per-step quantities of the four reduced arms in the hub frame (RomArms).

Three kernels, each the same formulas as the NumPy code it replaces (tested against it on
random inputs, tests/test_quad_fast_kernels.py), in scalar loops instead of a few dozen small
NumPy calls per control step (operators: softquad.quad.rom_arm_ops, module docstring):

* arm_moments: RomArms._arm_inertia_reference, the mass moments of the reconstructed arms,
    s = sum_k m o_k + R_k (S0 + B^T a_k),
    G = sum_k m o_k o_k^T + o_k sb_k^T + sa_k o_k^T + R_k G_k R_k^T,
    G_k = G0 + e(b_k)^T + e(a_k) + a_k^T C_lm b_k,  N_k = e(v_k)^T + a_k^T C_lm v_k,
    q = sum_k R_k B^T v_k,  h = sum_k o_k x q_k + R_k eps : N_k,  N = sum_k o_k q_k^T + R_k N_k R_k^T;
* rigid_rows_hub: RomArms._rigid_rows_hub for all arms, [R_k P_f ; [o_k] R_k P_f + R_k P_m(a_k)]
  with P_f = B^T, P_m = L0 + a_k . Leps;
* arm_loads: RomArmsNewton._arm_loads, the frame loads c_k + F_k a per arm;
* coupling_matrix: the inertia and hub-coupling matrix of RomArmsNewton._prepare;
* rotor_poses, external_wrench: RomArms' rotor points and axes, and the external root wrench.
"""

from __future__ import annotations

import numba
import numpy as np

from softquad.quad.vehicle_kernel import _mv as _rot  # R x for a 3 x 3 R

__all__ = ["arm_moments", "coupling_matrix", "rigid_rows_hub", "arm_loads", "rotor_poses", "external_wrench"]


@numba.njit(cache=True)
def _rot_t(R, x):  # pragma: no cover - compiled
    y = np.empty(3)
    for i in range(3):
        y[i] = R[0, i] * x[0] + R[1, i] * x[1] + R[2, i] * x[2]
    return y


@numba.njit(cache=True)
def _cross(a, b):  # pragma: no cover - compiled
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@numba.njit(cache=True)
def _moments_local(C9, flat_e, S0, B, a, b, v, Gk, Nk, sa, sb, qv):  # pragma: no cover - compiled
    """Arm-frame moments of one arm, in place: G_k += e(b)^T + e(a) + a^T C_lm b,
    N_k += e(v)^T + a^T C_lm v, and sa = S0 + B^T a, sb = S0 + B^T b, qv = B^T v."""
    r = a.shape[0]
    for c in range(3):
        sa[c], sb[c], qv[c] = S0[c], S0[c], 0.0
    for i in range(r):
        for c in range(3):
            sa[c] += a[i] * B[i, c]
            sb[c] += b[i] * B[i, c]
            qv[c] += v[i] * B[i, c]
    for n in range(9):
        l, m = n // 3, n % 3
        ea = 0.0
        eb = 0.0
        ev = 0.0
        for i in range(r):
            ea += flat_e[n, i] * a[i]
            eb += flat_e[n, i] * b[i]
            ev += flat_e[n, i] * v[i]
        qb = 0.0
        qvv = 0.0
        for i in range(r):
            tb = 0.0
            tv = 0.0
            for j in range(r):
                tb += C9[n, i, j] * b[j]
                tv += C9[n, i, j] * v[j]
            qb += a[i] * tb
            qvv += a[i] * tv
        Gk[l, m] += ea + qb
        Gk[m, l] += eb
        Nk[l, m] += qvv
        Nk[m, l] += ev


@numba.njit(cache=True)
def arm_moments(A, Vel, Bsec, R, o, m, S0, B, flat_e, C9, G0):  # pragma: no cover - compiled
    """(s (3,), G (3, 3), q (3,), h (3,), N (3, 3)) of all arms, hub frame (module docstring);
    Bsec: the second positions b of the cross moment (A for the plain second moment)."""
    n_arms = A.shape[0]
    s = np.zeros(3)
    G = np.zeros((3, 3))
    q = np.zeros(3)
    h = np.zeros(3)
    N = np.zeros((3, 3))
    Gk = np.empty((3, 3))
    Nk = np.empty((3, 3))
    sl, sbl, ql = np.empty(3), np.empty(3), np.empty(3)
    for k in range(n_arms):
        Rk, ok = R[k], o[k]
        Gk[:, :] = G0
        Nk[:, :] = 0.0
        _moments_local(C9, flat_e, S0, B, A[k], Bsec[k], Vel[k], Gk, Nk, sl, sbl, ql)
        sa = _rot(Rk, sl)
        sb = _rot(Rk, sbl)
        qk = _rot(Rk, ql)
        hl = np.array([Nk[1, 2] - Nk[2, 1], Nk[2, 0] - Nk[0, 2], Nk[0, 1] - Nk[1, 0]])  # eps : N_k
        oq = _cross(ok, qk)
        Rh = _rot(Rk, hl)
        for i in range(3):
            s[i] += m * ok[i] + sa[i]
            q[i] += qk[i]
            h[i] += oq[i] + Rh[i]
            for j in range(3):
                rg = 0.0
                rn = 0.0
                for c in range(3):
                    for d in range(3):
                        rg += Rk[i, c] * Gk[c, d] * Rk[j, d]
                        rn += Rk[i, c] * Nk[c, d] * Rk[j, d]
                G[i, j] += m * ok[i] * ok[j] + ok[i] * sb[j] + sa[i] * ok[j] + rg
                N[i, j] += ok[i] * qk[j] + rn
    return s, G, q, h, N


@numba.njit(cache=True)
def coupling_matrix(Mr, h, rows, K):  # pragma: no cover - compiled
    """(4r, 4r) I = blockdiag(M_r) / h^2 - U K^-1 U^T / h^2 of RomArmsNewton._prepare, with
    U the stacked rigid rows (rows[k].T) and K the locked inertia."""
    n_arms, _, r = rows.shape
    n = n_arms * r
    U = np.empty((n, 6))
    for k in range(n_arms):
        for c in range(r):
            for i in range(6):
                U[k * r + c, i] = rows[k, i, c]
    X = np.linalg.solve(K, np.ascontiguousarray(U.T))  # (6, n)
    out = -np.dot(U, X) / h**2
    Mh = Mr / h**2
    for k in range(n_arms):
        out[k * r : (k + 1) * r, k * r : (k + 1) * r] += Mh
    return out


@numba.njit(cache=True)
def rigid_rows_hub(A, R, o, B, L0, Leps):  # pragma: no cover - compiled
    """(n_arms, 6, r): RomArms._rigid_rows_hub(k, A[k]) for every arm."""
    n_arms, r = A.shape
    out = np.empty((n_arms, 6, r))
    for k in range(n_arms):
        Pm = L0.copy()
        for j in range(r):
            aj = A[k, j]
            for i in range(3):
                for c in range(r):
                    Pm[i, c] += aj * Leps[i, j, c]
        Rk, ok = R[k], o[k]
        for c in range(r):
            F = _rot(Rk, B[c])
            M = _rot(Rk, Pm[:, c])
            oF = _cross(ok, F)
            for i in range(3):
                out[k, i, c] = F[i]
                out[k, 3 + i, c] = oF[i] + M[i]
    return out


@numba.njit(cache=True)
def arm_loads(w, al, bvec, R, o, B, flat_e, flat_C, A0, h, coriolis):  # pragma: no cover - compiled
    """(cs (n_arms, r), Fs (n_arms, r, r)): RomArmsNewton._arm_loads; coriolis: h is a step
    (not statics) and w is not zero."""
    n_arms, r = A0.shape
    cs = np.empty((n_arms, r))
    Fs = np.empty((n_arms, r, r))
    for k in range(n_arms):
        Rk, ok = R[k], o[k]
        wk = _rot_t(Rk, w)
        ak = _rot_t(Rk, al)
        bu = _rot_t(Rk, bvec - _cross(al, ok) - _cross(w, _cross(w, ok)))
        # A = -[ak] - [wk]^2 with [wk]^2 = wk wk^T - |wk|^2 I
        Am = np.empty((3, 3))
        ww = wk[0] * wk[0] + wk[1] * wk[1] + wk[2] * wk[2]
        for i in range(3):
            for j in range(3):
                Am[i, j] = -(wk[i] * wk[j]) + (ww if i == j else 0.0)
        Am[0, 1] += ak[2]
        Am[0, 2] -= ak[1]
        Am[1, 0] -= ak[2]
        Am[1, 2] += ak[0]
        Am[2, 0] += ak[1]
        Am[2, 1] -= ak[0]
        Af = Am.reshape(9)
        c = np.dot(B, bu) + np.dot(Af, flat_e)
        F = np.dot(Af, flat_C).reshape(r, r)
        if coriolis:
            Wf = np.array([0.0, -wk[2], wk[1], wk[2], 0.0, -wk[0], -wk[1], wk[0], 0.0])
            Cw = np.dot(Wf, flat_C).reshape(r, r)
            F = F - (2.0 / h) * Cw
            c = c + (2.0 / h) * np.dot(Cw, A0[k])
        cs[k] = c
        Fs[k] = F
    return cs, Fs


@numba.njit(cache=True)
def tip_axis_centroid(xt, pairs, load_local):  # pragma: no cover - compiled
    """(unit thrust axis n, load-node centroid) of one arm's tip face, arm frame: n is the
    normalised sum of the differences of the face's tip_axis_pairs (quad.fem_arms)."""
    S = np.zeros(3)
    for p in range(pairs.shape[0]):
        for c in range(3):
            S[c] += xt[pairs[p, 1], c] - xt[pairs[p, 0], c]
    n = S / np.sqrt(S[0] * S[0] + S[1] * S[1] + S[2] * S[2])
    m = load_local.shape[0]
    mean = np.zeros(3)
    for i in range(m):
        mean += xt[load_local[i]]
    mean /= m
    return n, mean


@numba.njit(cache=True)
def rotor_poses(A, xt0, Vt, pairs, load_local, R, o):  # pragma: no cover - compiled
    """(points (n_arms, 3), axes (n_arms, 3)), hub frame: RomArmOperators.rotor_points_axes
    (the tip face's load-node centroid and its unit axis) placed by o_k + R_k."""
    n_arms = A.shape[0]
    k = xt0.shape[0]
    pts = np.empty((n_arms, 3))
    axes = np.empty((n_arms, 3))
    for arm in range(n_arms):
        xt = xt0 + np.dot(Vt, A[arm]).reshape(k, 3)
        n, mean = tip_axis_centroid(xt, pairs, load_local)
        pts[arm] = o[arm] + _rot(R[arm], mean)
        axes[arm] = _rot(R[arm], n)
    return pts, axes


@numba.njit(cache=True)
def external_wrench(b, al, w, mass, s, G, q, N, pts, axes, thrusts, torques):  # pragma: no cover
    """(6,) RomArms._external_wrench_reference: the resultant and moment about the hub origin of
    the uniform field b = g - a_O, Euler, centrifugal, Coriolis and rotor loads on the arms."""
    J = -G.copy()
    tr = G[0, 0] + G[1, 1] + G[2, 2]
    for i in range(3):
        J[i, i] += tr
    trN = N[0, 0] + N[1, 1] + N[2, 2]
    W = np.zeros(6)
    W[:3] = -_cross(w, _cross(w, s)) - 2.0 * _cross(w, q)
    W[3:] = -_cross(w, np.dot(J, w)) - 2.0 * (w * trN - np.dot(N.T, w))
    W[:3] += mass * b - _cross(al, s)
    W[3:] += _cross(s, b) - np.dot(J, al)
    for i in range(pts.shape[0]):
        f = thrusts[i] * axes[i]
        W[:3] += f
        W[3:] += _cross(pts[i], f) + torques[i] * axes[i]
    return W
