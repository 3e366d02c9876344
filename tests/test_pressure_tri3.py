"""The closed-form volume gradient and Hessian of linear cavity triangles (physics.pressure)
against the quadrature formulas they replace and against finite differences of the volume."""

from __future__ import annotations

import numpy as np

from softquad.fem.quadrature import triangle_rule
from softquad.fem.shape import triangle_shape
from softquad.physics.pressure import CavitySurface, quadrature_gradient, quadrature_hessian


def tri3_surface(triangles: np.ndarray) -> CavitySurface:
    qp, qw = triangle_rule(1)
    N, dN = triangle_shape(qp, 3)
    return CavitySurface("t", triangles, N, dN[:, :, 0], dN[:, :, 1], qw, 0.0)


def test_closed_form_equals_the_quadrature_formulas():
    rng = np.random.default_rng(4)
    x = rng.uniform(-0.02, 0.03, (40, 3))
    tri = rng.permutation(40)[:39].reshape(13, 3)
    s = tri3_surface(tri)
    xt = x[tri]
    g, H = s.gradient(x), s.hessian(x)
    scale_g, scale_h = np.abs(g).max(), np.abs(H).max()
    assert scale_g > 0 and scale_h > 0
    np.testing.assert_allclose(g, quadrature_gradient(s, xt), rtol=0, atol=1e-13 * scale_g)
    np.testing.assert_allclose(H, quadrature_hessian(s, xt), rtol=0, atol=1e-13 * scale_h)
    np.testing.assert_allclose(H, np.transpose(H, (0, 2, 1)), rtol=0, atol=0)  # exactly symmetric


def test_closed_form_matches_finite_differences_of_the_volume():
    rng = np.random.default_rng(5)
    x = rng.uniform(0.0, 0.01, (3, 3))
    s = tri3_surface(np.array([[0, 1, 2]]))
    g, H = s.gradient(x)[0].ravel(), s.hessian(x)[0]
    h = 1e-6
    for k in range(9):
        e = np.zeros(9)
        e[k] = h
        xp, xm = x + e.reshape(3, 3), x - e.reshape(3, 3)
        # V is cubic in x: the central difference of V is exact up to h^2 terms; of g, exact.
        dV = (s.volume(xp) - s.volume(xm)) / (2 * h)
        assert abs(dV - g[k]) <= 1e-6 * np.abs(g).max()
        dg = (s.gradient(xp)[0].ravel() - s.gradient(xm)[0].ravel()) / (2 * h)
        np.testing.assert_allclose(H[:, k], dg, rtol=0, atol=1e-8 * np.abs(H).max())
