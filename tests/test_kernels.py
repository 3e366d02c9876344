"""Fused element kernels against the reference path (softquad.materials law + fem.kinematics).

The reference is the NumPy material law, which test_materials checks by finite differences of
energy -> stress -> tangent and by the analytic eigensystem; here every numba kernel (all four
laws, tet4 and tet10, exact and PSD-projected Hessians) must reproduce it to round-off on
randomly deformed meshes, inverted elements included.
"""

import numpy as np
import pytest

from softquad.fem import kernels
from softquad.fem.elastic import element_values, element_values_numpy, law_kernel_available
from softquad.fem.kinematics import (
    deformation_gradients,
    element_hessians,
    element_hessians_numpy,
    element_kinematics,
    nodal_forces,
)
from softquad.fem.snh_kernel import snh_element_terms
from softquad.fem.svd3 import svd3_batch, sym_eig3_batch
from softquad.materials import Corotational, LinearElastic, NeoHookean, StableNeoHookean, rotation_variant_svd
from softquad.mesh import to_tet10
from softquad.mesh.generate import box_mesh

needs_numba = pytest.mark.skipif(not kernels.HAVE_NUMBA, reason="numba kernels disabled")


def _mesh(quadratic):
    m = box_mesh((1.0, 1.0, 1.0), (3, 2, 2))
    return to_tet10(m) if quadratic else m


def _deformed(mesh, amplitude, seed=3):
    """A random deformation (amplitude 0.3 inverts some elements) on top of a rotation and a
    stretch, so that F is far from the identity everywhere."""
    rng = np.random.default_rng(seed)
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return mesh.points @ (R @ np.diag([1.2, 0.9, 1.05])).T + amplitude * rng.standard_normal(
        mesh.points.shape
    )


def _close(a, b, rtol):
    """|a - b| <= rtol max|b| (entries of b that are NaN must be NaN in a too)."""
    nan = ~np.isfinite(b)
    assert np.array_equal(~np.isfinite(a), nan)
    scale = np.abs(b[~nan]).max(initial=0.0)
    assert np.abs(a[~nan] - b[~nan]).max(initial=0.0) <= rtol * scale


LAWS = [
    StableNeoHookean(2.4e5, 0.0),
    StableNeoHookean(2.4e5, 1.0e6),
    NeoHookean(2.4e5, 1.0e6),
    Corotational.from_youngs(75e6, 0.45),
    LinearElastic(2.0e5, 3.0e5),
]


@needs_numba
@pytest.mark.parametrize("quadratic", [False, True])
@pytest.mark.parametrize("law", LAWS, ids=lambda law: f"{type(law).__name__}-{law.lam:g}")
@pytest.mark.parametrize("amplitude", [0.05, 0.3])  # 0.3 inverts some elements
@pytest.mark.parametrize("project", [False, True])
def test_kernels_match_the_material_law(quadratic, law, amplitude, project):
    mesh = _mesh(quadratic)
    kin = element_kinematics(mesh.points, mesh.tets)
    x = _deformed(mesh, amplitude)
    if amplitude > 0.1:
        assert np.linalg.det(deformation_gradients(x, kin)).min() < 0  # inverted points exercised
    assert law_kernel_available(law)
    E, g, K = element_values(law, x, kin, 2, project)
    E_ref, g_ref, K_ref = element_values_numpy(law, x, kin, 2, project)
    # Round-off, amplified where F is close to singular (1/s terms of NH and the polar
    # decomposition): 1e-12 of the largest entry, while single entries agree to ~1e-15.
    for a, b in ((E, E_ref), (g, g_ref), (K, K_ref)):
        _close(a, b, 1e-12)
    assert np.array_equal(K, K.transpose(0, 2, 1), equal_nan=True)  # exactly symmetric by construction
    if project:
        finite = np.isfinite(K).all(axis=(1, 2))
        assert np.linalg.eigvalsh(K[finite]).min() >= -1e-10 * np.abs(K[finite]).max()


@needs_numba
@pytest.mark.parametrize("order", [0, 1])
def test_lower_orders_and_element_subsets(order):
    mesh = _mesh(True)
    kin = element_kinematics(mesh.points, mesh.tets)
    x = _deformed(mesh, 0.05)
    law = Corotational(2.0e5, 3.0e5)
    sub = np.array([5, 0, 17, 3])
    E, g, K = element_values(law, x, kin, order, elements=sub)
    E_ref, g_ref, _ = element_values_numpy(law, x, kin, 2, False)
    assert K is None and (g is None) == (order == 0)
    _close(E, E_ref[sub], 1e-13)
    if order:
        _close(g, g_ref[sub], 1e-13)


def test_a_law_without_kernel_uses_the_reference():
    class Custom(StableNeoHookean):
        pass

    mesh = _mesh(False)
    kin = element_kinematics(mesh.points, mesh.tets)
    x = _deformed(mesh, 0.05)
    law = Custom(2.4e5, 1e5)
    assert not law_kernel_available(law)
    a = element_values(law, x, kin, 2, True)
    b = element_values_numpy(law, x, kin, 2, True)
    for u, v in zip(a, b, strict=True):
        assert np.array_equal(u, v)


def test_neo_hookean_is_undefined_when_inverted():
    mesh = _mesh(False)
    kin = element_kinematics(mesh.points, mesh.tets)
    x = mesh.points.copy()
    x[:, 2] *= -1.0  # every element inverted
    E, g, K = element_values(NeoHookean(1e5, 1e5), x, kin, 2, True)
    assert np.all(np.inf == E) and np.isnan(g).all() and np.isnan(K).all()


@needs_numba
def test_svd3_matches_the_rotation_variant_svd():
    rng = np.random.default_rng(0)
    F = np.eye(3) + 0.5 * rng.standard_normal((500, 3, 3))
    F[:3] = np.eye(3)  # repeated singular values
    F[3] = np.diag([1.0, 1.0, 1e-9])
    F[4] = np.diag([2.0, 1e-7, -1e-8])  # nearly rank 1 and inverted
    F[5] = np.diag([1.0, 1.0, -1.0])
    U, s, V = svd3_batch(F)
    Ur, sr, Vr = rotation_variant_svd(F)
    assert np.allclose(s, sr, rtol=0, atol=1e-14)
    assert np.allclose(np.einsum("pia,pa,pja->pij", U, s, V), F, rtol=0, atol=1e-14)
    for M in (U, V):
        assert np.allclose(np.einsum("pki,pkj->pij", M, M), np.eye(3), atol=1e-14)
        assert np.allclose(np.linalg.det(M), 1.0, atol=1e-14)
    assert np.all(s[:, 0] >= s[:, 1]) and np.all(s[:, 1] >= np.abs(s[:, 2]))
    assert np.array_equal(np.sign(s[6:, 2]), np.sign(np.linalg.det(F[6:])))
    assert s[4, 2] < 0 and abs(s[4, 2] + 1e-8) < 1e-20  # small singular values to full accuracy


@needs_numba
def test_polar_rotation_is_the_rotation_of_the_svd():
    """The corotational energy and stress take R from the polar iteration
    (point_stress.polar); it must be the rotation-variant SVD's U V^T, and give up on
    inverted F (where the kernels fall back to the SVD form)."""
    from softquad.fem.point_stress import polar

    rng = np.random.default_rng(5)
    Q = np.linalg.qr(rng.standard_normal((400, 3, 3)))[0]
    Q *= np.sign(np.linalg.det(Q))[:, None, None]  # proper rotations
    stretch = np.exp(rng.uniform(-1.2, 1.2, (400, 3)))  # singular values 0.3 to 3.3
    F = np.einsum("pij,pj,pkj->pik", Q, stretch, Q[::-1])
    F[:3] = Q[:3] @ (np.eye(3) + 1e-6 * rng.standard_normal((3, 3, 3)))  # small strain
    F[3] = Q[3] @ np.diag([1.0, 1.0, 1e-6])  # nearly singular, not inverted
    U, _, V = svd3_batch(F)
    R_svd = np.einsum("pik,pjk->pij", U, V)
    for p in range(len(F)):
        ok, R = polar(tuple(F[p].ravel()))
        assert ok, p
        R = np.array(R).reshape(3, 3)
        assert np.abs(R - R_svd[p]).max() <= 1e-13 * max(1.0, np.linalg.cond(F[p]) * 1e-3), p
    assert not polar(tuple(np.diag([1.0, 1.0, -0.5]).ravel()))[0]


@needs_numba
@pytest.mark.parametrize("order", [0, 1])
def test_corotational_orders_0_and_1_with_inverted_elements_match_the_reference(order):
    mesh = _mesh(False)
    kin = element_kinematics(mesh.points, mesh.tets)
    x = _deformed(mesh, 0.3)  # inverts some elements: the SVD fallback
    assert np.linalg.det(deformation_gradients(x, kin)).min() < 0
    law = Corotational.from_youngs(75e6, 0.45)
    E, g, _ = element_values(law, x, kin, order)
    E_ref, g_ref, _ = element_values_numpy(law, x, kin, 1, False)
    _close(E, E_ref, 1e-12)
    if order:
        _close(g, g_ref, 1e-12)


@needs_numba
def test_sym_eig3_against_lapack():
    rng = np.random.default_rng(1)
    A = rng.standard_normal((300, 3, 3))
    A = A + A.transpose(0, 2, 1)
    A[0] = np.eye(3)
    A[1] = np.diag([1.0, 1.0, 2.0])
    w, Z = sym_eig3_batch(A)
    assert np.allclose(w, np.linalg.eigvalsh(A), rtol=0, atol=1e-14)
    assert np.allclose(np.einsum("pij,pjk->pik", A, Z), Z * w[:, None, :], atol=1e-14)
    assert np.allclose(np.einsum("pki,pkj->pij", Z, Z), np.eye(3), atol=1e-14)


@pytest.mark.parametrize("quadratic", [False, True])
@pytest.mark.parametrize("lam", [0.0, 1.0e6])
@pytest.mark.parametrize("amplitude", [0.05, 0.4])  # 0.4 inverts some elements
def test_fused_stable_neo_hookean_matches_the_material_law(quadratic, lam, amplitude):
    if not kernels.HAVE_NUMBA:
        pytest.skip("numba kernels disabled")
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


def _newton_equilibrium(assemble, n, f_red, tol):
    """Minimise E(u) - f.u by Newton with backtracking on the energy; |g| <= tol |f| stops it."""
    import scipy.sparse.linalg as spla

    u = np.zeros(n)
    for _ in range(60):
        E, g, H = assemble(u, 2)
        r = g - f_red
        if np.linalg.norm(r) <= tol * np.linalg.norm(f_red):
            return u
        du = -spla.spsolve(H.tocsc(), r)
        t, merit = 1.0, E - f_red @ u
        # a rise within the energy's round-off is accepted (near the solution it is all noise)
        while assemble(u + t * du, 0)[0] - f_red @ (u + t * du) > merit + 1e-13 * abs(merit) and t > 1e-8:
            t *= 0.5
        u = u + t * du
    raise AssertionError("Newton did not converge")


@needs_numba
@pytest.mark.parametrize("quadratic", [False, True])
@pytest.mark.parametrize("law", LAWS[1:], ids=lambda law: type(law).__name__)
def test_converged_states_of_fused_and_reference_paths_agree(quadratic, law):
    """The issue's criterion: with the same Newton tolerance, the state converged with the fused
    kernels writing into the CSR values (ties condensed element by element) equals the one
    converged with the reference path (NumPy law, full-DOF COO assembly, T^T H T) to 1e-6.
    Exact Hessians (quadratic convergence, so both runs stop at the same tolerance cleanly);
    the projected ones are compared entry by entry above."""
    import scipy.sparse as sp
    from test_assembly import reference, tied_problem

    from softquad.fem.assembly import ReducedAssembler
    from softquad.fem.kinematics import element_dofs

    points, dofmap, kin, _ = tied_problem(quadratic)
    blocks = {name: element_dofs(k.nodes) for name, k in kin.items()}
    asm = ReducedAssembler(dofmap, blocks)
    f_full = np.zeros(dofmap.n_full)
    f_full[2::3] = -0.05 * law.mu / len(points)  # N along -z, 0.05 mu m^2 in all: strains of some %
    f_red = dofmap.T.T @ f_full

    def fused(u, order):
        x = points + dofmap.expand(u).reshape(-1, 3)
        g, H = np.zeros(asm.n), np.zeros(asm.nnz)
        E = sum(asm.assemble_block(b, law, x, kin[b], order, False, g, H) for b in blocks)
        return E, g, asm.csr(H)

    def ref(u, order):
        x = points + dofmap.expand(u).reshape(-1, 3)
        Ks, gs, E = {}, {}, 0.0
        for b in blocks:
            e, gs[b], Ks[b] = element_values_numpy(law, x, kin[b], 2, False)
            E += e.sum()
        H, g = reference(dofmap, blocks, Ks, gs)
        return E, g, sp.csr_matrix(H)

    u_fused = _newton_equilibrium(fused, asm.n, f_red, 1e-9)
    u_ref = _newton_equilibrium(ref, asm.n, f_red, 1e-9)
    assert np.abs(u_fused).max() > 1e-3  # a real deflection (m), not the rest state
    assert np.abs(u_fused - u_ref).max() <= 1e-6 * np.abs(u_ref).max()


@needs_numba
@pytest.mark.parametrize("quadratic", [False, True])
@pytest.mark.parametrize("law", LAWS, ids=lambda law: f"{type(law).__name__}-{law.lam:g}")
@pytest.mark.parametrize("amplitude", [0.05, 0.3])  # 0.3 inverts some elements
def test_gradient_only_kernels_repeat_the_hessian_kernels_bit_for_bit(quadratic, law, amplitude):
    """Orders 0 and 1 run their own kernels (fem.gradient_kernels on fem.point_stress tuples);
    their energies and forces must be the Hessian kernels' (order 2) exactly, so that a
    gradient does not depend on whether a Hessian was assembled with it. With amplitude 0.3 the
    corotational law takes its SVD fallback and Neo-Hookean its infinite energy somewhere."""
    mesh = _mesh(quadratic)
    kin = element_kinematics(mesh.points, mesh.tets)
    x = _deformed(mesh, amplitude)
    E2, g2, _ = element_values(law, x, kin, 2)
    E1, g1, _ = element_values(law, x, kin, 1)
    E0, _, _ = element_values(law, x, kin, 0)
    assert np.array_equal(E1, E2, equal_nan=True) and np.array_equal(E0, E2, equal_nan=True)
    assert np.array_equal(g1, g2, equal_nan=True)
    sub = np.array([7, 2, 2, 0])  # a subset, with a repeat, in any order
    E_sub, g_sub, _ = element_values(law, x, kin, 1, elements=sub)
    assert np.array_equal(E_sub, E2[sub], equal_nan=True) and np.array_equal(g_sub, g2[sub], equal_nan=True)


@needs_numba
@pytest.mark.parametrize("quadratic", [False, True])
def test_assembled_gradient_of_a_tied_model_is_the_hessian_paths_bit_for_bit(quadratic):
    """The gradient-only kernel scatters plain elements by their DOF table and tie elements by
    their condensation entries (fem.csr_map); the reduced gradient must equal the one the
    Hessian kernel assembles, bit for bit, and T^T g of the NumPy path to round-off."""
    from softquad.arm.scene import build_arm_scene
    from softquad.fem.elastic import assemble_elastic
    from softquad.system.system import System

    s = System(build_arm_scene(level="coarse", order=2 if quadratic else 1).model)
    a = s.assembler
    rng = np.random.default_rng(5)
    x = s.rest_positions + 1e-3 * rng.standard_normal(s.rest_positions.shape)
    for t in s.elastic_terms:
        assert a.block(t.name).n_tie_elements > 0 or "spine" in t.name
        g1, g2, h2 = np.zeros(a.n), np.zeros(a.n), np.zeros(a.nnz)
        E1 = assemble_elastic(a, t.name, t.law, x, t.kinematics, 1, False, g1, None)
        E2 = assemble_elastic(a, t.name, t.law, x, t.kinematics, 2, False, g2, h2)
        assert E1 == E2 and np.array_equal(g1, g2)
        _, g_el, _ = element_values_numpy(t.law, x, t.kinematics, 1, False)
        g_ref = np.zeros(a.n)
        a.add_element_vectors(t.name, g_el, g_ref)
        _close(g1, g_ref, 1e-12)


@needs_numba
def test_the_element_kernels_load_from_the_disk_cache_in_a_new_process():
    """Every process would otherwise recompile them (about 1 s per law and order): numba finds
    a closure in its disk cache again only when its closure variables are plain values."""
    import subprocess
    import sys

    script = (
        "import numpy as np\n"
        "from softquad.arm.scene import build_arm_scene\n"
        "from softquad.fem import elastic\n"
        "from softquad.system.system import System\n"
        "s = System(build_arm_scene(level='tiny', order=1).model)\n"
        "for order in (0, 1, 2):\n"
        "    s.evaluate_at(s.rest_positions, order)\n"
        "misses = 0\n"
        "for t in s.elastic_terms:\n"
        "    element_values = elastic.element_values(t.law, s.rest_positions, t.kinematics, 1)\n"
        "    for order in (0, 1, 2):\n"
        "        for f in elastic._entries(*elastic._variant(elastic.law_code(t.law), order, False)):\n"
        "            misses += sum(f.stats.cache_misses.values())\n"
        "print(misses)\n"
    )
    runs = [subprocess.run([sys.executable, "-c", script], capture_output=True, text=True) for _ in range(2)]
    assert all(r.returncode == 0 for r in runs), runs[-1].stderr[-2000:]
    assert int(runs[1].stdout.split()[-1]) == 0  # the second process compiled nothing
