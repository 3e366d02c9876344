"""Reference evaluations of a ReducedModel through the terms' and laws' own NumPy code.

The online model (softquad.reduced.online) evaluates its potential and Newton matrix in fused
numba kernels (softquad.reduced.kernels, softquad.reduced.tangent_kernels). These functions
compute the same quantities the slow, independent way, element by element through the
materials' vectorised laws (softquad.materials: rotation-variant SVD and analytic
eigensystem), the cavity surface's own Hessian (softquad.physics.pressure) and the Galerkin
products of softquad.reduced.hyper.SampledSet: the references the kernels are tested against.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from softquad.physics.pressure import triangle_volumes

if TYPE_CHECKING:
    from softquad.reduced.online import ReducedModel, _Block


def element_tangents(b: _Block, x: np.ndarray) -> np.ndarray:
    """Exact element Hessians (s, 3nn, 3nn) of a block's sampled elements through the material
    law (NumPy): K_ab = sum_q W G_a C G_b."""
    kin = b.term.kinematics
    F = np.einsum("eai,eqaj->eqij", x[kin.nodes], kin.grads)
    s, Q = F.shape[:2]
    law: Any = b.term.law
    _, _, C = law.terms(F.reshape(-1, 3, 3), 2, False)
    C = C.reshape(s, Q, 3, 3, 3, 3)
    K = np.einsum("eq,eqaj,eqijkl,eqbl->eaibk", kin.weights, kin.grads, C, kin.grads)
    nd = 3 * kin.nodes.shape[1]
    return K.reshape(s, nd, nd)


def reference_tangent_parts(
    model: ReducedModel, a: np.ndarray, pressures: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None]:
    """(exact elastic tangent, pressure stiffness or None) as ReducedModel.tangent_parts, by
    the NumPy laws and SampledSet.reduce (the implementation before the fused tangent kernel).
    The moduli scales of set_stiffness_scales are applied (the laws are homogeneous in mu, lam)."""
    x = model.sampled_positions(a)
    H = np.zeros((model.r, model.r))
    for b in model.blocks:
        fused, nominal = (
            (model._snh, model._snh_nominal) if b.kind == "snh" else (model._cor, model._cor_nominal)
        )
        scale = fused[3][0] / nominal[3][0]
        H = H + scale * np.asarray(b.sampled.reduce(matrices=element_tangents(b, x))[2])
    if model._walls is None or not np.any(pressures):
        return H, None
    surf, _, cav, _, sampled = model._walls
    p = np.asarray(pressures, float)[cav]
    return H, sampled.reduce(matrices=surf.hessian(x) * (-p)[:, None, None])[2]


def reference_potential(model: ReducedModel, a: np.ndarray, order: int, pressures: np.ndarray):
    """(Pi, g, H) as ReducedModel.potential through the terms' own element code."""
    x = model.sampled_positions(a)
    r = model.r
    E, g, H = 0.0, np.zeros(r), np.zeros((r, r))
    for b in model.blocks:
        e_el, g_el, h_el = b.term.element_values(x, max(order, 1), project=False)
        assert g_el is not None
        e2, g2, h2 = b.sampled.reduce(e_el, g_el.reshape(len(e_el), -1), h_el)
        E += e2
        g += np.asarray(g2)
        if h2 is not None:
            H += h2
    if model._walls is not None:
        surf, _, cav, rest, sampled = model._walls
        p = -np.asarray(pressures, float)[cav]
        vol = triangle_volumes(x, surf)
        gt = surf.gradient(x).reshape(len(p), -1) * p[:, None]
        ht = surf.hessian(x) * p[:, None, None] if order >= 2 else None
        e2, g2, h2 = sampled.reduce(p * (vol - rest), gt, ht)
        E += e2
        g += np.asarray(g2)
        if h2 is not None:
            H += h2
    return E, (g if order >= 1 else None), (H if order >= 2 else None)
