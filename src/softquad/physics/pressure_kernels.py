"""Fused numba kernels of the cavity pressure term: one pass over the batched wall triangles.

Each pass gives what CavityPressureTerm.evaluate needs: the triangle volumes summed into their
cavities' volumes, and each triangle's gradient (and, when asked, Hessian) block already
multiplied by its weight (-p of its cavity). Linear (3-node) triangles in closed form
(softquad.physics.pressure, the NumPy reference these reproduce to round-off):
  V_t = 1/6 a . (b x c),   dV_t/da = (b x c)/6,  dV_t/db = (c x a)/6,  dV_t/dc = (a x b)/6,
  d2V_t/da db = -[c]x/6,   d2V_t/da dc = [b]x/6,  d2V_t/db dc = -[a]x/6   (H_ba = H_ab^T);
other triangles (6-node walls of tet10 bodies) by their CavitySurface's quadrature rule.
The NumPy path allocated about ten wall-sized temporaries per evaluation (einsum quadrature
volume, np.cross gradient, stacked skew Hessian). Measured on the shared 2-core machine
(provisional; the NumPy times vary 2-3x with the load): paper arm, 8088 tri3: 4.4-13.5 -> 1.0 ms
(gradient), 16-31 -> 4.4-5.8 ms (with Hessian);
coarse tet10 arm, 1088 tri6: 31 -> 1.6 ms, 46 -> 7.8 ms. What remains is mostly the
scatter of the blocks (fem.scatter), not these kernels.

Without numba (SOFTQUAD_NO_NUMBA=1) these functions stay plain Python; the term then keeps to
its NumPy path (the Python loop would be slow).
"""

from __future__ import annotations

import numpy as np

from softquad.fem.kernels import HAVE_NUMBA

__all__ = ["HAVE_NUMBA", "quad_wall_kernel", "quad_wall_values", "tri3_wall_kernel", "tri3_wall_values"]


def _tri3_wall_kernel(x, triangles, group, weight, order, volumes, grad, hess):
    """volumes[group[t]] += V_t; grad[t] = weight[t] dV_t/dx (3, 3) when order >= 1;
    hess[t] = weight[t] d2V_t/dx2 (9, 9) when order >= 2 (every entry written).

    x (n, 3); triangles (k, 3) int64; group (k,) int64 (the cavity of each triangle, or
    arange(k) for per-triangle volumes); weight (k,); volumes zeroed by the caller."""
    k = triangles.shape[0]
    for t in range(k):
        i0, i1, i2 = triangles[t, 0], triangles[t, 1], triangles[t, 2]
        a0, a1, a2 = x[i0, 0], x[i0, 1], x[i0, 2]
        b0, b1, b2 = x[i1, 0], x[i1, 1], x[i1, 2]
        c0, c1, c2 = x[i2, 0], x[i2, 1], x[i2, 2]
        # b x c, c x a, a x b in np.cross's operation order (same round-off as the reference).
        bc0, bc1, bc2 = b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0
        volumes[group[t]] += (a0 * bc0 + a1 * bc1 + a2 * bc2) / 6.0
        if order < 1:
            continue
        w = weight[t]
        ca0, ca1, ca2 = c1 * a2 - c2 * a1, c2 * a0 - c0 * a2, c0 * a1 - c1 * a0
        ab0, ab1, ab2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
        grad[t, 0, 0], grad[t, 0, 1], grad[t, 0, 2] = bc0 / 6.0 * w, bc1 / 6.0 * w, bc2 / 6.0 * w
        grad[t, 1, 0], grad[t, 1, 1], grad[t, 1, 2] = ca0 / 6.0 * w, ca1 / 6.0 * w, ca2 / 6.0 * w
        grad[t, 2, 0], grad[t, 2, 1], grad[t, 2, 2] = ab0 / 6.0 * w, ab1 / 6.0 * w, ab2 / 6.0 * w
        if order < 2:
            continue
        H = hess[t]
        for r in range(9):
            for c in range(9):
                H[r, c] = 0.0
        # s = w p/6 for p = a, b, c; block (A, B) of the 9x9 is sign * [s]x with
        # (0,1) -[c]x, (0,2) [b]x, (1,0) [c]x, (1,2) -[a]x, (2,0) -[b]x, (2,1) [a]x.
        for node in range(3):
            i = triangles[t, node]
            s0, s1, s2 = x[i, 0] / 6.0 * w, x[i, 1] / 6.0 * w, x[i, 2] / 6.0 * w
            # the two blocks holding +[s]x and the two holding -[s]x of this node's position
            if node == 0:
                pa, pb, ma, mb = 2, 1, 1, 2
            elif node == 1:
                pa, pb, ma, mb = 0, 2, 2, 0
            else:
                pa, pb, ma, mb = 1, 0, 0, 1
            _put_skew(H, 3 * pa, 3 * pb, s0, s1, s2, 1.0)
            _put_skew(H, 3 * ma, 3 * mb, s0, s1, s2, -1.0)


def _put_skew(H, r, c, s0, s1, s2, sign):
    """H[r:r+3, c:c+3] = sign [s]x (the diagonal stays as it is: zero)."""
    H[r, c + 1] = sign * -s2
    H[r, c + 2] = sign * s1
    H[r + 1, c] = sign * s2
    H[r + 1, c + 2] = sign * -s0
    H[r + 2, c] = sign * -s1
    H[r + 2, c + 1] = sign * s0


def _quad_wall_kernel(x, triangles, group, weight, N, A, B, qw, order, volumes, grad, hess):
    """The quadrature path (any triangle, used for 6-node walls) of _tri3_wall_kernel, with the
    rule of physics.pressure.quadrature_gradient / quadrature_hessian: per point q
      V += w_q/3 X . (X_xi x X_eta),  g_a += w_q/3 (N_a X_xi x X_eta + A_a X_eta x X + B_a X x X_xi),
      H_ab += w_q/3 [v_ab]x,  v_ab = (N_a B_b - B_a N_b) X_xi + (A_a N_b - N_a A_b) X_eta
                                    + (B_a A_b - A_a B_b) X
    (N, A, B: (Q, nt) shape values and their xi / eta derivatives, qw (Q,) the weights)."""
    k, nt = triangles.shape
    Q = qw.shape[0]
    xl = np.empty((nt, 3))
    g = np.empty((nt, 3))
    v = np.empty((nt, nt, 3))
    X, Xs, Xt = np.empty(3), np.empty(3), np.empty(3)
    for t in range(k):
        for a in range(nt):
            for i in range(3):
                xl[a, i] = x[triangles[t, a], i]
        g[:] = 0.0
        v[:] = 0.0
        vol = 0.0
        for q in range(Q):
            for i in range(3):
                X[i], Xs[i], Xt[i] = 0.0, 0.0, 0.0
                for a in range(nt):
                    X[i] += N[q, a] * xl[a, i]
                    Xs[i] += A[q, a] * xl[a, i]
                    Xt[i] += B[q, a] * xl[a, i]
            c00 = Xs[1] * Xt[2] - Xs[2] * Xt[1]
            c01 = Xs[2] * Xt[0] - Xs[0] * Xt[2]
            c02 = Xs[0] * Xt[1] - Xs[1] * Xt[0]
            wq = qw[q]
            vol += wq * (X[0] * c00 + X[1] * c01 + X[2] * c02)
            if order < 1:
                continue
            c10, c11, c12 = (
                Xt[1] * X[2] - Xt[2] * X[1],
                Xt[2] * X[0] - Xt[0] * X[2],
                Xt[0] * X[1] - Xt[1] * X[0],
            )
            c20, c21, c22 = (
                X[1] * Xs[2] - X[2] * Xs[1],
                X[2] * Xs[0] - X[0] * Xs[2],
                X[0] * Xs[1] - X[1] * Xs[0],
            )
            for a in range(nt):
                n_, a_, b_ = wq * N[q, a], wq * A[q, a], wq * B[q, a]
                g[a, 0] += n_ * c00 + a_ * c10 + b_ * c20
                g[a, 1] += n_ * c01 + a_ * c11 + b_ * c21
                g[a, 2] += n_ * c02 + a_ * c12 + b_ * c22
            if order < 2:
                continue
            for a in range(nt):
                for b in range(nt):
                    k1 = wq * (N[q, a] * B[q, b] - B[q, a] * N[q, b])
                    k2 = wq * (A[q, a] * N[q, b] - N[q, a] * A[q, b])
                    k3 = wq * (B[q, a] * A[q, b] - A[q, a] * B[q, b])
                    for i in range(3):
                        v[a, b, i] += k1 * Xs[i] + k2 * Xt[i] + k3 * X[i]
        volumes[group[t]] += vol / 3.0
        if order < 1:
            continue
        w = weight[t]
        for a in range(nt):
            for i in range(3):
                grad[t, a, i] = g[a, i] / 3.0 * w
        if order < 2:
            continue
        H = hess[t]
        for a in range(nt):
            for b in range(nt):
                r, c = 3 * a, 3 * b
                s0, s1, s2 = v[a, b, 0] / 3.0 * w, v[a, b, 1] / 3.0 * w, v[a, b, 2] / 3.0 * w
                H[r, c], H[r + 1, c + 1], H[r + 2, c + 2] = 0.0, 0.0, 0.0
                _put_skew(H, r, c, s0, s1, s2, 1.0)


if HAVE_NUMBA:  # pragma: no branch
    import numba

    # Serial and GIL-free, like the scatter kernels (one thread measured fastest on 2 cores).
    _put_skew = numba.njit(cache=True, nogil=True, inline="always")(_put_skew)
    _tri3_wall_kernel = numba.njit(cache=True, nogil=True)(_tri3_wall_kernel)
    _quad_wall_kernel = numba.njit(cache=True, nogil=True)(_quad_wall_kernel)

#: The compiled kernels (plain Python without numba).
tri3_wall_kernel = _tri3_wall_kernel
quad_wall_kernel = _quad_wall_kernel


def tri3_wall_values(
    x: np.ndarray,
    triangles: np.ndarray,
    group: np.ndarray,
    n_groups: int,
    weight: np.ndarray,
    order: int,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Group volumes (n_groups,) m^3, weighted gradient blocks (k, 3, 3) (order >= 1) and
    weighted Hessian blocks (k, 9, 9) (order >= 2) of linear wall triangles.

    group[t] names the volume triangle t adds to (its cavity, or t itself for per-triangle
    volumes); weight[t] multiplies its gradient and Hessian blocks."""
    volumes, grad, hess = _outputs(triangles.shape[0], 3, n_groups, order)
    tri3_wall_kernel(*_inputs(x, triangles, group, weight), order, volumes, grad, hess)
    return _results(volumes, grad, hess, order)


def quad_wall_values(
    x: np.ndarray,
    triangles: np.ndarray,
    group: np.ndarray,
    n_groups: int,
    weight: np.ndarray,
    order: int,
    rule: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """tri3_wall_values for triangles of any node count nt by the quadrature `rule` = (N, dxi,
    deta, w) of their CavitySurface: volumes (n_groups,), gradient blocks (k, nt, 3) and
    Hessian blocks (k, 3 nt, 3 nt), weighted."""
    k, nt = triangles.shape
    N, A, B, qw = (np.ascontiguousarray(r, dtype=float) for r in rule)
    volumes, grad, hess = _outputs(k, nt, n_groups, order)
    quad_wall_kernel(*_inputs(x, triangles, group, weight), N, A, B, qw, order, volumes, grad, hess)
    return _results(volumes, grad, hess, order)


def _inputs(x, triangles, group, weight) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The kernels' contiguous inputs (x, triangles, group, weight) with the dtypes they compile for."""
    return (
        np.ascontiguousarray(x, dtype=float),
        np.ascontiguousarray(triangles, dtype=np.int64),
        np.ascontiguousarray(group, dtype=np.int64),
        np.ascontiguousarray(weight, dtype=float),
    )


def _outputs(k: int, nt: int, n_groups: int, order: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zeroed volumes and the block arrays the kernels fill (empty below their order)."""
    grad = np.empty((k, nt, 3)) if order >= 1 else np.empty((0, nt, 3))
    hess = np.empty((k, 3 * nt, 3 * nt)) if order >= 2 else np.empty((0, 3 * nt, 3 * nt))
    return np.zeros(n_groups), grad, hess


def _results(volumes, grad, hess, order: int) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    return volumes, (grad if order >= 1 else None), (hess if order >= 2 else None)
