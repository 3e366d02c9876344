"""Quadrature rules on the reference tetrahedron and triangle.

Reference tetrahedron: {xi, eta, zeta >= 0, xi + eta + zeta <= 1}, volume 1/6.
Reference triangle: {xi, eta >= 0, xi + eta <= 1}, area 1/2.
Weights sum to the reference measure, so  int f dV = sum_q w_q f(p_q) |det J|.
"""

from __future__ import annotations

from functools import cache

import numpy as np


@cache
def tet_rule(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """(points (q,3), weights (q,)) exact for polynomials of the given total degree."""
    if degree <= 1:
        return np.full((1, 3), 0.25), np.array([1.0 / 6.0])
    if degree == 2:
        # Symmetric 4-point rule (Keast 1986, rule 2): a = (5 + 3 sqrt5)/20, b = (5 - sqrt5)/20.
        a = (5.0 + 3.0 * np.sqrt(5.0)) / 20.0
        b = (5.0 - np.sqrt(5.0)) / 20.0
        pts = np.array([[b, b, b], [a, b, b], [b, a, b], [b, b, a]])
        return pts, np.full(4, 1.0 / 24.0)
    return collapsed_tet_rule(degree)


def collapsed_tet_rule(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Conical (Duffy) product of Gauss-Legendre rules; exact to `degree`, all weights > 0.

    xi = u, eta = v (1 - u), zeta = w (1 - u)(1 - v), |J| = (1 - u)^2 (1 - v): a polynomial of
    total degree p in (xi, eta, zeta) becomes degree <= p + 2 in u, so n = ceil((p + 3) / 2)
    Gauss points per direction integrate it exactly.
    """
    n = int(np.ceil((degree + 3) / 2))
    g, gw = np.polynomial.legendre.leggauss(n)
    g = 0.5 * (g + 1.0)
    gw = 0.5 * gw
    u, v, w = np.meshgrid(g, g, g, indexing="ij")
    wu, wv, ww = np.meshgrid(gw, gw, gw, indexing="ij")
    xi = u
    eta = v * (1 - u)
    zeta = w * (1 - u) * (1 - v)
    jac = (1 - u) ** 2 * (1 - v)
    pts = np.stack([xi.ravel(), eta.ravel(), zeta.ravel()], axis=1)
    return pts, (wu * wv * ww * jac).ravel()


@cache
def triangle_rule(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """(points (q,2), weights (q,)) on the reference triangle, exact to `degree`."""
    if degree <= 1:
        return np.array([[1.0 / 3.0, 1.0 / 3.0]]), np.array([0.5])
    if degree == 2:
        pts = np.array([[1 / 6, 1 / 6], [2 / 3, 1 / 6], [1 / 6, 2 / 3]])
        return pts, np.full(3, 1.0 / 6.0)
    # Conical product rule for any degree (positive weights): xi = u, eta = v (1 - u), |J| = 1 - u.
    n = int(np.ceil((degree + 2) / 2))
    g, gw = np.polynomial.legendre.leggauss(n)
    g = 0.5 * (g + 1.0)
    gw = 0.5 * gw
    u, v = np.meshgrid(g, g, indexing="ij")
    wu, wv = np.meshgrid(gw, gw, indexing="ij")
    pts = np.stack([u.ravel(), (v * (1 - u)).ravel()], axis=1)
    return pts, (wu * wv * (1 - u)).ravel()
