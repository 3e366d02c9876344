"""Fused and shared-work kernels against the reference material-law path."""

import numpy as np
import pytest

from softquad.fem.kinematics import (
    deformation_gradients,
    element_hessians,
    element_hessians_numpy,
    element_kinematics,
    nodal_forces,
)
from softquad.fem.snh_kernel import snh_element_terms
from softquad.materials import Corotational, StableNeoHookean
from softquad.mesh import to_tet10
from softquad.mesh.generate import box_mesh


def _mesh(quadratic):
    m = box_mesh((1.0, 1.0, 1.0), (3, 2, 2))
    return to_tet10(m) if quadratic else m


@pytest.mark.parametrize("quadratic", [False, True])
@pytest.mark.parametrize("lam", [0.0, 1.0e6])
@pytest.mark.parametrize("amplitude", [0.05, 0.4])  # 0.4 inverts some elements
def test_fused_stable_neo_hookean_matches_the_material_law(quadratic, lam, amplitude):
    mesh = _mesh(quadratic)
    law = StableNeoHookean(2.4e5, lam)
    kin = element_kinematics(mesh.points, mesh.tets)
    x = mesh.points + amplitude * np.random.default_rng(3).standard_normal(mesh.points.shape)
    F = deformation_gradients(x, kin)
    m, Q = F.shape[:2]
    Ff = F.reshape(-1, 3, 3)
    if amplitude > 0.1:
        assert np.linalg.det(Ff).min() < 0  # the case with inverted elements is exercised
    e_ref = (law.energy_density(Ff).reshape(m, Q) * kin.weights).sum(axis=1)
    g_ref = nodal_forces(law.pk1(Ff).reshape(m, Q, 3, 3), kin)
    h_ref = element_hessians_numpy(law.tangent(Ff).reshape(m, Q, 9, 9), kin)
    e, g, h = snh_element_terms(x, kin, law.mu, law.lam, 2)
    assert np.allclose(e, e_ref, rtol=1e-12, atol=1e-12 * np.abs(e_ref).max())
    assert np.allclose(g, g_ref, rtol=1e-12, atol=1e-12 * np.abs(g_ref).max())
    assert np.allclose(h, h_ref, rtol=1e-12, atol=1e-12 * np.abs(h_ref).max())


def test_numba_element_hessians_match_numpy():
    mesh = _mesh(True)
    kin = element_kinematics(mesh.points, mesh.tets)
    C = np.random.default_rng(4).standard_normal((kin.n_elements, kin.grads.shape[1], 9, 9))
    a, b = element_hessians(C, kin), element_hessians_numpy(C, kin)
    assert np.allclose(a, b, rtol=1e-13, atol=1e-13 * np.abs(b).max())


@pytest.mark.parametrize("project", [False, True])
def test_corotational_terms_share_one_svd_and_agree(project):
    law = Corotational.from_youngs(75e6, 0.45)
    F = np.eye(3) + 0.3 * np.random.default_rng(5).standard_normal((50, 3, 3))
    psi, P, C = law.terms(F, 2, project)
    assert np.allclose(psi, law.energy_density(F), rtol=1e-13)
    assert np.allclose(P, law.pk1(F), rtol=1e-13, atol=1e-6)
    assert np.allclose(C, law.tangent(F, project=project), rtol=1e-12, atol=1e-3)
