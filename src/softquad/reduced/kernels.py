"""Fused numba kernels of the online reduced model: energies and nodal forces of the sampled
elements and wall triangles, on the sampled nodes only.

The online gradient is  g(a) = V_loc^T f_loc,  f_loc = sum_e xi_e f_e(x_loc)  scattered onto the
q sampled nodes, x_loc = X_loc + V_loc a (softquad.reduced.online). These kernels compute
sum_e xi_e W_e and f_loc for one block in one call, with no Python loop over elements and no
temporary per-element arrays; the reduced tangent (rarely needed: chord iterations) is
softquad.reduced.tangent_kernels.

Laws (the same formulas as the full model, tested against it):
  Stable Neo-Hookean (softquad.fem.snh_kernel): psi = 1/2 [mu (I_C - 3) + (lam + mu)(J - alpha)^2],
      P = mu F + (lam + mu)(J - alpha) cof F,  alpha = 1 + mu / (lam + mu);
  corotational (softquad.materials.corotational): psi = mu |F - R|^2 + lam/2 (tr(R^T F) - 3)^2,
      P = 2 mu (F - R) + lam (tr(R^T F) - 3) R, with R the polar rotation of F, computed by
      Higham's scaled Newton iteration X <- (g X + X^{-T}/g)/2 (Higham 1986, "Computing the polar
      decomposition", SIAM J. Sci. Stat. Comput. 7; Higham, Functions of Matrices, 2008, alg. 8.20),
      which for det F > 0 equals the rotation-variant SVD's U V^T and costs a few 3x3 inverses.
Cavity walls (softquad.physics.pressure): V_t = 1/3 sum_q w x . (x_xi x x_eta), any triangle
  order (the quadrature tables are passed in), potential -p_c xi_t (V_t - V_t0).
"""

from __future__ import annotations

import numpy as np

from softquad.fem.kernels import HAVE_NUMBA

if not HAVE_NUMBA:  # pragma: no cover - numba is a dependency
    raise ImportError("softquad.reduced needs numba")

import numba

_POLAR_TOL = 1e-13
_POLAR_MAX = 40


@numba.njit(cache=True)
def _deformation_gradient(x, nodes, G, e, q, F):  # pragma: no cover - compiled
    nn = nodes.shape[1]
    for i in range(3):
        for j in range(3):
            s = 0.0
            for a in range(nn):
                s += x[nodes[e, a], i] * G[e, q, a, j]
            F[i, j] = s


@numba.njit(cache=True)
def _cofactor(F, C):  # pragma: no cover - compiled
    C[0, 0] = F[1, 1] * F[2, 2] - F[1, 2] * F[2, 1]
    C[0, 1] = F[1, 2] * F[2, 0] - F[1, 0] * F[2, 2]
    C[0, 2] = F[1, 0] * F[2, 1] - F[1, 1] * F[2, 0]
    C[1, 0] = F[0, 2] * F[2, 1] - F[0, 1] * F[2, 2]
    C[1, 1] = F[0, 0] * F[2, 2] - F[0, 2] * F[2, 0]
    C[1, 2] = F[0, 1] * F[2, 0] - F[0, 0] * F[2, 1]
    C[2, 0] = F[0, 1] * F[1, 2] - F[0, 2] * F[1, 1]
    C[2, 1] = F[0, 2] * F[1, 0] - F[0, 0] * F[1, 2]
    C[2, 2] = F[0, 0] * F[1, 1] - F[0, 1] * F[1, 0]
    return F[0, 0] * C[0, 0] + F[0, 1] * C[0, 1] + F[0, 2] * C[0, 2]


@numba.njit(cache=True)
def _scatter(P, nodes, G, e, q, w, f):  # pragma: no cover - compiled
    """f[node_a] += w P G_a (the element gradient dW/dx_a of one integration point)."""
    nn = nodes.shape[1]
    for a in range(nn):
        n = nodes[e, a]
        for i in range(3):
            s = 0.0
            for j in range(3):
                s += P[i, j] * G[e, q, a, j]
            f[n, i] += w * s


@numba.njit(cache=True)
def snh_forces(x, nodes, G, W, xi, mu, lam, f):  # pragma: no cover - compiled
    """sum_e xi_e W_e, and f += sum_e xi_e dW_e/dx (Stable Neo-Hookean); returns the energy."""
    m, Q = W.shape
    k = lam + mu
    alpha = 1.0 + mu / k
    F = np.empty((3, 3))
    C = np.empty((3, 3))
    P = np.empty((3, 3))
    energy = 0.0
    for e in range(m):
        for q in range(Q):
            w = W[e, q] * xi[e]
            _deformation_gradient(x, nodes, G, e, q, F)
            J = _cofactor(F, C)
            ic = 0.0
            for i in range(3):
                for j in range(3):
                    ic += F[i, j] * F[i, j]
            energy += w * 0.5 * (mu * (ic - 3.0) + k * (J - alpha) ** 2)
            c = k * (J - alpha)
            for i in range(3):
                for j in range(3):
                    P[i, j] = mu * F[i, j] + c * C[i, j]
            _scatter(P, nodes, G, e, q, w, f)
    return energy


@numba.njit(cache=True)
def polar_rotation(F, R):  # pragma: no cover - compiled
    """R = polar rotation of F (det F > 0) by scaled Newton; returns False if it did not converge
    or det F <= 0 (an inverted element, where the corotational law needs the signed SVD)."""
    X = F.copy()
    Y = np.empty((3, 3))
    for it in range(_POLAR_MAX):
        d = _cofactor(X, Y)  # Y = cof X = det(X) X^{-T}
        if not d > 0.0:
            return False
        # Frobenius-norm scaling g = (|X^{-1}| / |X|)^{1/2} (Higham 2008, eq. 8.25), early only.
        nx = 0.0
        ny = 0.0
        for i in range(3):
            for j in range(3):
                nx += X[i, j] * X[i, j]
                ny += Y[i, j] * Y[i, j]
        g = (np.sqrt(ny) / abs(d) / np.sqrt(nx)) ** 0.5 if it < 6 else 1.0
        delta = 0.0
        for i in range(3):
            for j in range(3):
                v = 0.5 * (g * X[i, j] + Y[i, j] / (d * g))
                delta += (v - X[i, j]) ** 2
                R[i, j] = v
        X[:, :] = R
        if delta <= _POLAR_TOL**2 * 3.0:
            return True
    return False


@numba.njit(cache=True)
def corotational_forces(x, nodes, G, W, xi, mu, lam, f):  # pragma: no cover - compiled
    """sum_e xi_e W_e and f += sum_e xi_e dW_e/dx (corotational); returns (energy, ok). ok is
    False if an element's polar decomposition failed (inverted element)."""
    m, Q = W.shape
    F = np.empty((3, 3))
    R = np.empty((3, 3))
    P = np.empty((3, 3))
    energy = 0.0
    for e in range(m):
        for q in range(Q):
            w = W[e, q] * xi[e]
            _deformation_gradient(x, nodes, G, e, q, F)
            if not polar_rotation(F, R):
                return energy, False
            tr = 0.0
            dev = 0.0
            for i in range(3):
                for j in range(3):
                    tr += R[i, j] * F[i, j]
                    dev += (F[i, j] - R[i, j]) ** 2
            energy += w * (mu * dev + 0.5 * lam * (tr - 3.0) ** 2)
            c = lam * (tr - 3.0)
            for i in range(3):
                for j in range(3):
                    P[i, j] = 2.0 * mu * (F[i, j] - R[i, j]) + c * R[i, j]
            _scatter(P, nodes, G, e, q, w, f)
    return energy, True


@numba.njit(cache=True)
def wall_forces(x, tri, N, dxi, deta, qw, scale, rest, f, order):  # pragma: no cover - compiled
    """Pressure potential of wall triangles: sum_t scale_t (V_t(x) - rest_t) and, for order >= 1,
    f += scale_t dV_t/dx (scale_t = -p_c(t) xi_t). Returns the energy."""
    k, nt = tri.shape
    Q = qw.shape[0]
    energy = 0.0
    X = np.empty(3)
    Xs = np.empty(3)
    Xt = np.empty(3)
    for t in range(k):
        st = scale[t]
        if st == 0.0:
            continue
        vol = 0.0
        for q in range(Q):
            for i in range(3):
                X[i] = 0.0
                Xs[i] = 0.0
                Xt[i] = 0.0
            for a in range(nt):
                n = tri[t, a]
                for i in range(3):
                    X[i] += N[q, a] * x[n, i]
                    Xs[i] += dxi[q, a] * x[n, i]
                    Xt[i] += deta[q, a] * x[n, i]
            c00 = Xs[1] * Xt[2] - Xs[2] * Xt[1]
            c01 = Xs[2] * Xt[0] - Xs[0] * Xt[2]
            c02 = Xs[0] * Xt[1] - Xs[1] * Xt[0]
            vol += qw[q] * (X[0] * c00 + X[1] * c01 + X[2] * c02) / 3.0
            if order < 1:
                continue
            # d/dx_a of x.(x_xi x x_eta): N_a (x_xi x x_eta) + dxi_a (x_eta x x) + deta_a (x x x_xi)
            c10 = Xt[1] * X[2] - Xt[2] * X[1]
            c11 = Xt[2] * X[0] - Xt[0] * X[2]
            c12 = Xt[0] * X[1] - Xt[1] * X[0]
            c20 = X[1] * Xs[2] - X[2] * Xs[1]
            c21 = X[2] * Xs[0] - X[0] * Xs[2]
            c22 = X[0] * Xs[1] - X[1] * Xs[0]
            wq = st * qw[q] / 3.0
            for a in range(nt):
                n = tri[t, a]
                na, da, ea = N[q, a], dxi[q, a], deta[q, a]
                f[n, 0] += wq * (na * c00 + da * c10 + ea * c20)
                f[n, 1] += wq * (na * c01 + da * c11 + ea * c21)
                f[n, 2] += wq * (na * c02 + da * c12 + ea * c22)
        energy += st * (vol - rest[t])
    return energy


@numba.njit(cache=True)
def triangle_volumes(x, tri, N, dxi, deta, qw, cavity, n_cavities):  # pragma: no cover - compiled
    """Enclosed volume of every cavity from all its wall triangles (m^3)."""
    k, nt = tri.shape
    Q = qw.shape[0]
    out = np.zeros(n_cavities)
    X = np.empty(3)
    Xs = np.empty(3)
    Xt = np.empty(3)
    for t in range(k):
        vol = 0.0
        for q in range(Q):
            for i in range(3):
                X[i] = 0.0
                Xs[i] = 0.0
                Xt[i] = 0.0
            for a in range(nt):
                n = tri[t, a]
                for i in range(3):
                    X[i] += N[q, a] * x[n, i]
                    Xs[i] += dxi[q, a] * x[n, i]
                    Xt[i] += deta[q, a] * x[n, i]
            c0 = Xs[1] * Xt[2] - Xs[2] * Xt[1]
            c1 = Xs[2] * Xt[0] - Xs[0] * Xt[2]
            c2 = Xs[0] * Xt[1] - Xs[1] * Xt[0]
            vol += qw[q] * (X[0] * c0 + X[1] * c1 + X[2] * c2) / 3.0
        out[cavity[t]] += vol
    return out


@numba.njit(cache=True)
def fused_potential(
    a,
    base,
    rows,
    order,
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
    tri,
    N,
    dxi,
    deta,
    qw,
    tri_scale,
    tri_rest,
):  # pragma: no cover - compiled
    """One call per reduced evaluation: x = base + rows a on the q sampled nodes, the weighted
    energies and forces of the sampled Stable Neo-Hookean and corotational elements (weights
    already include xi) and wall triangles (tri_scale = -p xi), and g = rows^T f.
    Returns (energy, g (r,), ok); ok is False where an element is inverted."""
    q3, r = rows.shape
    q = q3 // 3
    x = base + np.dot(rows, a).reshape(q, 3)  # BLAS gemv
    f = np.zeros((q, 3))
    E = 0.0
    F = np.empty((3, 3))
    C = np.empty((3, 3))
    P = np.empty((3, 3))
    R = np.empty((3, 3))
    m, Q = snh_W.shape
    for e in range(m):
        mu = snh_mu[e]
        k = snh_lam[e] + mu
        alpha = 1.0 + mu / k
        for qq in range(Q):
            w = snh_W[e, qq]
            _deformation_gradient(x, snh_nodes, snh_G, e, qq, F)
            J = _cofactor(F, C)
            if not J > 0.0:
                return np.inf, np.zeros(r), False
            ic = 0.0
            for i in range(3):
                for j in range(3):
                    ic += F[i, j] * F[i, j]
            E += w * 0.5 * (mu * (ic - 3.0) + k * (J - alpha) ** 2)
            c = k * (J - alpha)
            for i in range(3):
                for j in range(3):
                    P[i, j] = mu * F[i, j] + c * C[i, j]
            _scatter(P, snh_nodes, snh_G, e, qq, w, f)
    m, Q = cor_W.shape
    for e in range(m):
        mu = cor_mu[e]
        lam = cor_lam[e]
        for qq in range(Q):
            w = cor_W[e, qq]
            _deformation_gradient(x, cor_nodes, cor_G, e, qq, F)
            if not polar_rotation(F, R):
                return np.inf, np.zeros(r), False
            tr = 0.0
            dev = 0.0
            for i in range(3):
                for j in range(3):
                    tr += R[i, j] * F[i, j]
                    dev += (F[i, j] - R[i, j]) ** 2
            E += w * (mu * dev + 0.5 * lam * (tr - 3.0) ** 2)
            c = lam * (tr - 3.0)
            for i in range(3):
                for j in range(3):
                    P[i, j] = 2.0 * mu * (F[i, j] - R[i, j]) + c * R[i, j]
            _scatter(P, cor_nodes, cor_G, e, qq, w, f)
    if tri.shape[0] > 0:
        E += wall_forces(x, tri, N, dxi, deta, qw, tri_scale, tri_rest, f, 1)
    g = np.dot(f.reshape(q3), rows) if order >= 1 else np.zeros(r)
    return E, g, True


@numba.njit(cache=True)
def tip_frames(a, frame_base, frame_rows, frame_local, frame_rest):  # pragma: no cover - compiled
    """The tip-frame rotations (k, 3, 3): the best-fit (Kabsch) rotation of each tip patch from the SVD
    of its cross-covariance H = sum (x_i - c)(X_i - C)^T, as softquad.system.probes computes it."""
    qf3 = frame_rows.shape[0]
    xf = frame_base + np.dot(frame_rows, a).reshape(qf3 // 3, 3)
    k, pp = frame_local.shape
    rot = np.empty((k, 3, 3))
    H = np.empty((3, 3))
    c = np.empty(3)
    for t in range(k):
        for i in range(3):
            s = 0.0
            for j in range(pp):
                s += xf[frame_local[t, j], i]
            c[i] = s / pp
        for i in range(3):
            for j in range(3):
                s = 0.0
                for n in range(pp):
                    s += (xf[frame_local[t, n], i] - c[i]) * frame_rest[t, n, j]
                H[i, j] = s
        # Kabsch: R = U diag(1, 1, det(U V^T)) V^T from the SVD of H (a flat patch has a rank-2
        # H, which the polar iteration cannot take).
        U, _, Vt = np.linalg.svd(H)
        d = np.linalg.det(U @ Vt)
        for i in range(3):
            U[i, 2] *= 1.0 if d >= 0 else -1.0
        rot[t] = U @ Vt
    return rot
