"""Finite-difference checks of the whole assembled system, mass and gravity.

Gradients and Hessians of System.elastic (all four laws, tet4 and tet10) and System.pressure
are checked against central differences on a small randomly deformed mesh with no constraints,
so that the reduced unknowns are all the nodal displacements.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from softquad.materials import Corotational, LinearElastic, NeoHookean, StableNeoHookean
from softquad.mesh import to_tet10
from softquad.mesh.generate import block_with_cavity, box_mesh
from softquad.model.model import Body, Cavity, MaterialAssignment, Model
from softquad.model.state import Control
from softquad.physics import BodyForceTerm, ElasticityTerm
from softquad.system import System

SIZE = (0.02, 0.015, 0.01)
LAWS = {
    "stable_neo_hookean": StableNeoHookean.from_youngs(1e5, 0.4),
    "neo_hookean": NeoHookean.from_youngs(1e5, 0.4),
    "corotational": Corotational.from_youngs(1e5, 0.4),
    "linear": LinearElastic.from_youngs(1e5, 0.4),
}
HYPERELASTIC = ["stable_neo_hookean", "neo_hookean", "corotational"]


def elastic(sys_: System, x, order: int, project: bool = False):
    """(energy, reduced gradient, Hessian data) of the elasticity terms alone."""
    terms = [t for t in sys_.terms if isinstance(t, ElasticityTerm)]
    ev = sys_.evaluate_at(x, order, "projected" if project else "exact", terms=terms)
    return ev.energy, ev.gradient, ev.hessian


def pressure(sys_: System, x, p, order: int):
    """(energy, reduced gradient, Hessian data) of the cavity pressure term alone."""
    ev = sys_.evaluate_at(x, order, "exact", control=Control(p), terms=[sys_.cavity_term])
    return ev.energy, ev.gradient, ev.hessian


def gravity_force(sys_: System):
    t = next(t for t in sys_.terms if isinstance(t, BodyForceTerm))
    return t.force(t.gravity)


def make_system(mesh, law, **kw) -> System:
    return System(Model(bodies=(Body("b", mesh, (MaterialAssignment(law, 1100.0),)),), **kw))


@pytest.fixture(scope="module", params=[1, 2], ids=["tet4", "tet10"])
def mesh(request):
    m = box_mesh(SIZE, (2, 2, 1))
    return to_tet10(m) if request.param == 2 else m


def deformed(mesh, amplitude=0.05, seed=3):
    rng = np.random.default_rng(seed)
    F = np.eye(3) + 0.1 * rng.uniform(-1, 1, (3, 3))
    x = mesh.points @ F.T
    return x + amplitude * 0.01 * rng.uniform(-1, 1, x.shape)


def fd_gradient(f, x, h):
    g = np.zeros(x.size)
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        g[i] = (f((x.ravel() + e).reshape(x.shape)) - f((x.ravel() - e).reshape(x.shape))) / (2 * h)
    return g


def fd_jacobian(grad, x, h):
    cols = []
    for i in range(x.size):
        e = np.zeros(x.size)
        e[i] = h
        cols.append(
            (grad((x.ravel() + e).reshape(x.shape)) - grad((x.ravel() - e).reshape(x.shape))) / (2 * h)
        )
    return np.array(cols).T


@pytest.mark.parametrize("law_name", list(LAWS))
def test_elastic_gradient_and_hessian(mesh, law_name):
    sys_ = make_system(mesh, LAWS[law_name])
    assert sys_.dofmap.n_reduced == sys_.n_dofs
    np.testing.assert_array_equal(sys_.dofmap.free_dofs, np.arange(sys_.n_dofs))
    x = deformed(mesh)
    E, g, hdata = elastic(sys_, x, 2, project=False)
    H = sys_.assembler.csr(hdata).toarray()
    h = 1e-7 * max(SIZE)
    g_fd = fd_gradient(lambda y: elastic(sys_, y, 0)[0], x, h)
    err_g = np.abs(g - g_fd).max() / np.abs(g).max()
    H_fd = fd_jacobian(lambda y: elastic(sys_, y, 1)[1], x, h)
    err_h = np.abs(H - H_fd).max() / np.abs(H).max()
    print(f"{law_name}: gradient rel err {err_g:.1e}, Hessian rel err {err_h:.1e}")
    assert err_g < 1e-6
    assert err_h < 1e-6
    np.testing.assert_allclose(H, H.T, rtol=0, atol=1e-10 * np.abs(H).max())


@pytest.mark.parametrize("law_name", list(LAWS))
def test_zero_force_at_rest(mesh, law_name):
    sys_ = make_system(mesh, LAWS[law_name])
    E, g, _ = elastic(sys_, sys_.rest_positions, 1)
    x = deformed(mesh)
    g_scale = np.abs(elastic(sys_, x, 1)[1]).max()
    if law_name == "stable_neo_hookean":
        # SOFA's form psi = 1/2 [mu (I_C - 3) + (lam + mu) (J - alpha)^2] has the constant
        # psi(I) = mu^2 / (2 (lam + mu)) (sofa-notes.md): harmless, it has no force.
        law = LAWS[law_name]
        rest = np.prod(SIZE) * law.mu**2 / (2 * (law.lam + law.mu))
        assert abs(E - rest) < 1e-12 * rest
    else:
        assert abs(E) < 1e-14 * abs(elastic(sys_, x, 0)[0])
    assert np.abs(g).max() < 1e-12 * g_scale


@pytest.mark.parametrize("law_name", HYPERELASTIC)
def test_energy_invariant_under_rigid_rotation(mesh, law_name):
    sys_ = make_system(mesh, LAWS[law_name])
    x = deformed(mesh)
    R = Rotation.from_rotvec([0.7, -1.1, 0.4]).as_matrix()
    E0 = elastic(sys_, x, 0)[0]
    E1 = elastic(sys_, x @ R.T + np.array([0.3, -0.1, 2.0]), 0)[0]
    assert abs(E1 - E0) < 1e-10 * abs(E0)


def test_linear_law_is_not_rotation_invariant(mesh):
    """Guard that the rotation test can fail: small-strain elasticity is not objective."""
    sys_ = make_system(mesh, LAWS["linear"])
    x = deformed(mesh)
    R = Rotation.from_rotvec([0.7, -1.1, 0.4]).as_matrix()
    assert abs(elastic(sys_, x @ R.T, 0)[0] / elastic(sys_, x, 0)[0] - 1) > 0.1


@pytest.mark.parametrize("order", [1, 2], ids=["tet4", "tet10"])
def test_pressure_gradient_and_hessian(order):
    mesh = block_with_cavity((0.02, 0.02, 0.02), (0.01, 0.01, 0.01), 0.01, order=order)
    sys_ = make_system(mesh, LAWS["stable_neo_hookean"], cavities=(Cavity("c", "b", "cavity"),))
    p = np.array([2.5e3])
    x = deformed(mesh, seed=5)
    E, g, hdata = pressure(sys_, x, p, 2)
    H = sys_.assembler.csr(hdata).toarray()
    h = 1e-7 * 0.02
    g_fd = fd_gradient(lambda y: pressure(sys_, y, p, 0)[0], x, h)
    H_fd = fd_jacobian(lambda y: pressure(sys_, y, p, 1)[1], x, h)
    err_g = np.abs(g - g_fd).max() / np.abs(g).max()
    err_h = np.abs(H - H_fd).max() / np.abs(H).max()
    print(f"pressure tet{4 if order == 1 else 10}: gradient {err_g:.1e}, Hessian {err_h:.1e}")
    assert err_g < 1e-6
    assert err_h < 1e-6
    # Energy -p (V - V0): zero at rest, and the rest volume is the cavity box.
    assert abs(pressure(sys_, sys_.rest_positions, p, 0)[0]) < 1e-12 * abs(E)
    np.testing.assert_allclose(sys_.cavities[0].rest_volume, 1e-6, rtol=1e-12)


@pytest.mark.parametrize("lumped", [False, True], ids=["consistent", "lumped"])
@pytest.mark.parametrize("order", [1, 2], ids=["tet4", "tet10"])
def test_mass_and_gravity(order, lumped):
    m = box_mesh(SIZE, (3, 2, 2))
    mesh = to_tet10(m) if order == 2 else m
    rho = 1100.0
    g = np.array([0.0, -3.0, -9.81])
    sys_ = make_system(mesh, LAWS["linear"], gravity=g, lumped_mass=lumped)
    mass = rho * np.prod(SIZE)
    np.testing.assert_allclose(sys_.total_mass(), mass, rtol=1e-12)
    M = sys_.mass_full
    # The mass matrix is I_3-blocked: each component carries the full mass.
    for k in range(3):
        e = np.zeros(sys_.n_dofs)
        e[k::3] = 1.0
        np.testing.assert_allclose(e @ (M @ e), mass, rtol=1e-12)
    np.testing.assert_allclose(gravity_force(sys_).reshape(-1, 3).sum(axis=0), mass * g, rtol=1e-12)
    if lumped:
        D = M.tocoo()
        off = D.row != D.col
        assert np.all(D.data[off] == 0.0)
        assert np.all(M.diagonal() > 0.0)
    else:
        assert np.all(np.linalg.eigvalsh(M.toarray()) > 0.0)


def test_body_force_cache_follows_the_acceleration():
    """The body force keeps its last mat-vec; a changed acceleration must not reuse it."""
    import scipy.sparse as sp

    from softquad.physics.loads import BodyForceTerm

    rng = np.random.default_rng(3)
    n = 5
    mass = sp.random(3 * n, 3 * n, density=0.4, random_state=4, format="csr")
    term = BodyForceTerm(mass + mass.T, np.array([0.0, 0.0, -9.81]), rng.normal(size=(n, 3)))
    for a in (np.array([0.0, 0.0, -9.81]), np.array([0.0, 0.0, -9.81]), np.array([1.0, 2.0, -3.0])):
        np.testing.assert_array_equal(term.force(a), (mass + mass.T) @ np.tile(a, n))
    with pytest.raises(ValueError):
        term.force(a)[0] = 1.0  # shared with later calls, so read-only
