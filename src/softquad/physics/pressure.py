"""Pressurised cavities: enclosed volume of a closed surface, its gradient and Hessian.

A cavity is a closed triangle surface (3- or 6-node triangles) on a body. Its enclosed volume,
by the divergence theorem,
    V(x) = 1/3 oint x . n dA = 1/3 sum_tri int_ref x . (x_xi  x  x_eta) dxi deta,
is a polynomial in the nodal positions, integrated exactly by a triangle rule of degree 1
(linear triangles; then V = 1/6 sum (x_a x x_b) . x_c) or 4 (quadratic triangles).
A pressure p (Pa, physical, independent of dt) contributes the potential  -p (V(x) - V0):
its gradient -p dV/dx is SOFA's SurfacePressureConstraint row H^T times p (the consistent
nodal load of a uniform pressure), its Hessian -p d2V/dx2 the exact pressure stiffness.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softquad.errors import MeshError
from softquad.fem.quadrature import triangle_rule
from softquad.fem.shape import triangle_shape


def _skew(v: np.ndarray) -> np.ndarray:
    """[v]x for v (..., 3) -> (..., 3, 3), with [v]x w = v x w."""
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )


@dataclass(frozen=True)
class CavitySurface:
    """A closed, consistently oriented cavity wall with global node indices."""

    name: str
    triangles: np.ndarray  # (k, 3|6) global node indices, oriented so that V(rest) > 0
    N: np.ndarray  # (Q, nt)
    dxi: np.ndarray  # (Q, nt)
    deta: np.ndarray  # (Q, nt)
    w: np.ndarray  # (Q,)
    rest_volume: float

    def volume(self, x: np.ndarray) -> float:
        return float(_volume(x, self).sum())

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """dV/dx per triangle node: (k, nt, 3)."""
        xt = x[self.triangles]
        X = np.einsum("qa,kai->kqi", self.N, xt)
        Xs = np.einsum("qa,kai->kqi", self.dxi, xt)
        Xt = np.einsum("qa,kai->kqi", self.deta, xt)
        c0 = np.cross(Xs, Xt)
        c1 = np.cross(Xt, X)
        c2 = np.cross(X, Xs)
        g = (
            np.einsum("q,qa,kqi->kai", self.w, self.N, c0)
            + np.einsum("q,qa,kqi->kai", self.w, self.dxi, c1)
            + np.einsum("q,qa,kqi->kai", self.w, self.deta, c2)
        )
        return g / 3.0

    def hessian(self, x: np.ndarray) -> np.ndarray:
        """d2V/dx2 per triangle: (k, 3 nt, 3 nt) (symmetric)."""
        xt = x[self.triangles]
        k, nt, _ = xt.shape
        X = np.einsum("qa,kai->kqi", self.N, xt)
        Xs = np.einsum("qa,kai->kqi", self.dxi, xt)
        Xt = np.einsum("qa,kai->kqi", self.deta, xt)
        N, A, B, w = self.N, self.dxi, self.deta, self.w
        # Second derivative of the triple product x . (x_xi x x_eta):
        #   H_ab = 1/3 sum_q w [v_ab]x,  v_ab = (N_a B_b - B_a N_b) x_xi + (A_a N_b - N_a A_b) x_eta
        #                                      + (B_a A_b - A_a B_b) x
        # (antisymmetric coefficients, so H_ab^T = H_ba and H is symmetric).
        c1 = w[:, None, None] * (N[:, :, None] * B[:, None, :] - B[:, :, None] * N[:, None, :])
        c2 = w[:, None, None] * (A[:, :, None] * N[:, None, :] - N[:, :, None] * A[:, None, :])
        c3 = w[:, None, None] * (B[:, :, None] * A[:, None, :] - A[:, :, None] * B[:, None, :])
        v = (
            np.einsum("qab,kqi->kabi", c1, Xs)
            + np.einsum("qab,kqi->kabi", c2, Xt)
            + np.einsum("qab,kqi->kabi", c3, X)
        )
        H = np.transpose(_skew(v), (0, 1, 3, 2, 4))  # (k, a, i, b, j)
        return H.reshape(k, 3 * nt, 3 * nt) / 3.0


def triangle_volumes(x: np.ndarray, s: CavitySurface) -> np.ndarray:
    """Each triangle's contribution 1/3 int x . n dA to the enclosed volume (k,)."""
    return _volume(x, s)


def _volume(x: np.ndarray, s: CavitySurface) -> np.ndarray:
    xt = x[s.triangles]
    X = np.einsum("qa,kai->kqi", s.N, xt)
    Xs = np.einsum("qa,kai->kqi", s.dxi, xt)
    Xt = np.einsum("qa,kai->kqi", s.deta, xt)
    return np.einsum("q,kqi,kqi->k", s.w, X, np.cross(Xs, Xt)) / 3.0


def cavity_surface(name: str, triangles: np.ndarray, rest_points: np.ndarray) -> CavitySurface:
    """Compile a closed surface; orient it so that positive pressure inflates it."""
    triangles = np.asarray(triangles, dtype=np.int64)
    nt = triangles.shape[1]
    degree = 1 if nt == 3 else 4
    qp, qw = triangle_rule(degree)
    N, dN = triangle_shape(qp, nt)
    surf = CavitySurface(name, triangles, N, dN[:, :, 0], dN[:, :, 1], qw, 0.0)
    v0 = float(_volume(rest_points, surf).sum())
    scale = np.ptp(rest_points[triangles[:, :3]].reshape(-1, 3), axis=0).max() ** 3
    if abs(v0) <= 1e-9 * scale:
        raise MeshError(
            f"cavity surface {name!r} encloses no volume ({v0:.3e} m^3): it is open, flat or "
            "its triangles are inconsistently oriented; check it with "
            "softquad.mesh.check_closed_surface"
        )
    if v0 < 0:
        # Reverse the winding: swap corners 1 and 2 (and for tri6 the mid nodes of edges
        # (0,1) <-> (2,0), i.e. columns 3 and 5).
        perm = [0, 2, 1] if nt == 3 else [0, 2, 1, 5, 4, 3]
        triangles = triangles[:, perm]
        surf = CavitySurface(name, triangles, N, dN[:, :, 0], dN[:, :, 1], qw, 0.0)
        v0 = -v0
    return CavitySurface(name, triangles, N, dN[:, :, 0], dN[:, :, 1], qw, v0)
