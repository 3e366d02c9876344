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
from softquad.physics.pressure_kernels import HAVE_NUMBA, quad_wall_values, tri3_wall_values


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
        return _tri3_gradient(xt) if xt.shape[1] == 3 else quadrature_gradient(self, xt)

    def hessian(self, x: np.ndarray) -> np.ndarray:
        """d2V/dx2 per triangle: (k, 3 nt, 3 nt) (symmetric)."""
        xt = x[self.triangles]
        return _tri3_hessian(xt) if xt.shape[1] == 3 else quadrature_hessian(self, xt)


def quadrature_gradient(s: CavitySurface, xt: np.ndarray) -> np.ndarray:
    """dV/dx per triangle node (k, nt, 3) by the surface's quadrature rule, for the
    triangles' node positions xt (k, nt, 3)."""
    X = np.einsum("qa,kai->kqi", s.N, xt)
    Xs = np.einsum("qa,kai->kqi", s.dxi, xt)
    Xt = np.einsum("qa,kai->kqi", s.deta, xt)
    c0 = np.cross(Xs, Xt)
    c1 = np.cross(Xt, X)
    c2 = np.cross(X, Xs)
    g = (
        np.einsum("q,qa,kqi->kai", s.w, s.N, c0)
        + np.einsum("q,qa,kqi->kai", s.w, s.dxi, c1)
        + np.einsum("q,qa,kqi->kai", s.w, s.deta, c2)
    )
    return g / 3.0


def quadrature_hessian(s: CavitySurface, xt: np.ndarray) -> np.ndarray:
    """d2V/dx2 per triangle (k, 3 nt, 3 nt) by the surface's quadrature rule."""
    k, nt, _ = xt.shape
    X = np.einsum("qa,kai->kqi", s.N, xt)
    Xs = np.einsum("qa,kai->kqi", s.dxi, xt)
    Xt = np.einsum("qa,kai->kqi", s.deta, xt)
    N, A, B, w = s.N, s.dxi, s.deta, s.w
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


# Linear triangles in closed form (what the degree-1 rule integrates exactly, without the
# einsums: the cavity term was ~10 % of a paper-arm Newton evaluation):
#   V = 1/6 a . (b x c);  dV/da = (b x c)/6, dV/db = (c x a)/6, dV/dc = (a x b)/6;
#   d2V/da db = -[c]x / 6, d2V/da dc = [b]x / 6, d2V/db dc = -[a]x / 6 (H_ba = H_ab^T).
def _tri3_gradient(xt: np.ndarray) -> np.ndarray:
    a, b, c = xt[:, 0], xt[:, 1], xt[:, 2]
    return np.stack([np.cross(b, c), np.cross(c, a), np.cross(a, b)], axis=1) / 6.0


def _tri3_hessian(xt: np.ndarray) -> np.ndarray:
    k = xt.shape[0]
    sa, sb, sc = (_skew(xt[:, i] / 6.0) for i in range(3))
    H = np.zeros((k, 3, 3, 3, 3))  # (k, node a, component i, node b, component j)
    H[:, 0, :, 1, :], H[:, 0, :, 2, :] = -sc, sb
    H[:, 1, :, 0, :], H[:, 1, :, 2, :] = sc, -sa
    H[:, 2, :, 0, :], H[:, 2, :, 1, :] = -sb, sa
    return H.reshape(k, 9, 9)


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


class CavityPressureTerm:
    """Potential  -sum_c p_c (V_c(x) - V0_c)  of pressurised cavities (Pa, physical).

    All cavity walls form one batch (one kernel call and one scatter per evaluation), each
    triangle weighted by the pressure of its cavity; per-cavity blocks only where walls mix
    3- and 6-node triangles (bodies of different element order).
    """

    name = "cavity_pressure"
    conservative = True

    def __init__(self, cavities: tuple[CavitySurface, ...]):
        self.cavities = tuple(cavities)
        self.rest_volumes = np.array([c.rest_volume for c in self.cavities])
        self.walls: CavitySurface | None = None
        if self.cavities and len({c.triangles.shape[1] for c in self.cavities}) == 1:
            c0 = self.cavities[0]
            tri = np.vstack([c.triangles for c in self.cavities])
            self.walls = CavitySurface("walls", tri, c0.N, c0.dxi, c0.deta, c0.w, 0.0)
            self.wall_cavity = np.repeat(
                np.arange(len(self.cavities)), [len(c.triangles) for c in self.cavities]
            )
        # Batched walls go through the fused kernels (softquad.physics.pressure_kernels: closed
        # form for 3-node, quadrature for 6-node triangles); the NumPy path below stays the
        # reference, the path of mixed walls and the fallback without numba.
        self.use_kernel = HAVE_NUMBA and self.walls is not None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cavities)

    def blocks(self) -> dict[str, np.ndarray]:
        from softquad.fem.kinematics import element_dofs

        if self.walls is not None:
            return {"cavity_walls": element_dofs(self.walls.triangles)}
        return {"cavity:" + c.name: element_dofs(c.triangles) for c in self.cavities}

    def volumes(self, x: np.ndarray) -> np.ndarray:
        """Enclosed volume of every cavity (m^3)."""
        if self.use_kernel:
            return self._kernel(x, None, 0)[0]
        if self.walls is not None:
            per_tri = triangle_volumes(x, self.walls)
            return np.bincount(self.wall_cavity, per_tri, minlength=len(self.cavities))
        return np.array([c.volume(x) for c in self.cavities])

    def evaluate(self, inputs, order: int, mode: str, out) -> None:
        pressures = inputs.control.cavity_pressures
        if not np.any(pressures):
            return
        x = inputs.x
        if mode == "projected_no_pressure":
            order = min(order, 1)
        order = min(order, getattr(out, "order", order))
        if self.use_kernel:
            # One pass: cavity volumes and the blocks already weighted by -p of their cavity.
            vol, g, H = self._kernel(x, -pressures[self.wall_cavity], order)
            out.add_energy(-float(pressures @ (vol - self.rest_volumes)))
            if g is not None:
                out.add_element_vectors("cavity_walls", g)
            if H is not None:
                out.add_element_matrices("cavity_walls", H)
            return
        out.add_energy(-float(pressures @ (self.volumes(x) - self.rest_volumes)))
        if self.walls is not None:
            w = -pressures[self.wall_cavity]  # per triangle
            if order >= 1:
                out.add_element_vectors("cavity_walls", self.walls.gradient(x) * w[:, None, None])
            if order >= 2:
                out.add_element_matrices("cavity_walls", self.walls.hessian(x) * w[:, None, None])
            return
        for c, p in zip(self.cavities, pressures, strict=True):
            if p == 0.0:
                continue
            if order >= 1:
                out.add_element_vectors("cavity:" + c.name, -p * c.gradient(x))
            if order >= 2:
                out.add_element_matrices("cavity:" + c.name, -p * c.hessian(x))

    def _kernel(
        self,
        x: np.ndarray,
        weight: np.ndarray | None,
        order: int,
        triangles: np.ndarray | slice | None = None,
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """tri3_wall_values on the batched walls: per-cavity volumes and the blocks weighted by
        `weight` (None: unit weights); for a triangle subset (all: triangles = slice(None)),
        per-triangle volumes of those triangles instead."""
        assert self.walls is not None
        if triangles is None:
            tri, group, n = self.walls.triangles, self.wall_cavity, len(self.cavities)
        else:
            tri = self.walls.triangles[triangles]
            n = len(tri)
            group = np.arange(n)
        if weight is None:
            weight = np.ones(len(tri))
        if tri.shape[1] == 3:
            return tri3_wall_values(x, tri, group, n, weight, order)
        rule = (self.walls.N, self.walls.dxi, self.walls.deta, self.walls.w)
        return quad_wall_values(x, tri, group, n, weight, order, rule)

    def volume_gradient_blocks(self, x: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """(block, element vectors) of dV_c/dx for every cavity c (the load of a unit pressure)."""
        if self.walls is None:
            return [("cavity:" + c.name, c.gradient(x)) for c in self.cavities]
        g = self._kernel(x, None, 1)[1] if self.use_kernel else self.walls.gradient(x)
        return [
            ("cavity_walls", g * (self.wall_cavity == c)[:, None, None]) for c in range(len(self.cavities))
        ]

    def triangle_values(
        self, x: np.ndarray, order: int, triangles: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Per wall triangle (batched walls): its volume share (k,), dV/dx (k, nt, 3) and
        d2V/dx2 (k, 3nt, 3nt), for all triangles or the subset `triangles` (hyper-reduction).
        Multiply by -p of the triangle's cavity (self.wall_cavity) for the pressure term."""
        if self.walls is None:
            raise NotImplementedError("per-triangle values need walls of one triangle type")
        if self.use_kernel:
            subset = slice(None) if triangles is None else np.asarray(triangles, dtype=np.int64)
            return self._kernel(x, None, order, subset)
        w = self.walls
        if triangles is not None:
            t = np.asarray(triangles, dtype=np.int64)
            w = CavitySurface(w.name, w.triangles[t], w.N, w.dxi, w.deta, w.w, 0.0)
        vol = triangle_volumes(x, w)
        return vol, (w.gradient(x) if order >= 1 else None), (w.hessian(x) if order >= 2 else None)
