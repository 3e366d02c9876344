"""Fused numba kernel of the cavity pressure term on linear (3-node) wall triangles.

One pass over the wall triangles gives what CavityPressureTerm.evaluate needs, in closed form
(softquad.physics.pressure, the NumPy reference it reproduces to round-off):
  V_t = 1/6 a . (b x c),   dV_t/da = (b x c)/6,  dV_t/db = (c x a)/6,  dV_t/dc = (a x b)/6,
  d2V_t/da db = -[c]x/6,   d2V_t/da dc = [b]x/6,  d2V_t/db dc = -[a]x/6   (H_ba = H_ab^T),
with each triangle's blocks already multiplied by its weight (-p of its cavity), and the
triangle volumes summed into their cavities' volumes. The NumPy path (einsum quadrature volume,
np.cross gradient, stacked skew Hessian) allocated about ten temporaries of the walls' size per
evaluation and measured about 13 ms (gradient) / 31 ms (with the Hessian) on the paper arm
(8088 triangles, provisional); see the report of branch cavk for the kernel's numbers.

Without numba (SOFTQUAD_NO_NUMBA=1) these functions stay plain Python; the term then keeps to
its NumPy path (the Python loop would be slow).
"""

from __future__ import annotations

import numpy as np

from softquad.fem.kernels import HAVE_NUMBA

__all__ = ["HAVE_NUMBA", "tri3_wall_values", "tri3_wall_kernel"]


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


if HAVE_NUMBA:  # pragma: no branch
    import numba

    # Serial and GIL-free, like the scatter kernels (one thread measured fastest on 2 cores).
    _put_skew = numba.njit(cache=True, nogil=True, inline="always")(_put_skew)
    _tri3_wall_kernel = numba.njit(cache=True, nogil=True)(_tri3_wall_kernel)

#: The compiled kernel (plain Python without numba).
tri3_wall_kernel = _tri3_wall_kernel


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
    k = triangles.shape[0]
    volumes = np.zeros(n_groups)
    grad = np.empty((k, 3, 3)) if order >= 1 else np.empty((0, 3, 3))
    hess = np.empty((k, 9, 9)) if order >= 2 else np.empty((0, 9, 9))
    tri3_wall_kernel(
        np.ascontiguousarray(x, dtype=float),
        np.ascontiguousarray(triangles, dtype=np.int64),
        np.ascontiguousarray(group, dtype=np.int64),
        np.ascontiguousarray(weight, dtype=float),
        order,
        volumes,
        grad,
        hess,
    )
    return volumes, (grad if order >= 1 else None), (hess if order >= 2 else None)
