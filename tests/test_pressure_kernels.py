"""The fused tri3 cavity kernel (physics.pressure_kernels) against the NumPy reference of
physics.pressure (volumes, weighted gradient and Hessian blocks, the term's evaluation through
a System) and against finite differences of the enclosed volume."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from softquad.materials import StableNeoHookean
from softquad.mesh.generate import block_with_cavity
from softquad.model.model import Body, Cavity, MaterialAssignment, Model
from softquad.model.state import Control
from softquad.physics.pressure import CavityPressureTerm, cavity_surface, triangle_volumes
from softquad.physics.pressure_kernels import (
    HAVE_NUMBA,
    quad_wall_kernel,
    quad_wall_values,
    tri3_wall_kernel,
    tri3_wall_values,
)
from softquad.physics.term import TermInputs
from softquad.system import System


def two_cavities(seed: int) -> tuple[CavityPressureTerm, np.ndarray]:
    """Two closed hull surfaces (random points, 1-2 cm apart, off the origin) as one term, and
    the rest positions of their nodes."""
    rng = np.random.default_rng(seed)
    pts, tris, n = [], [], 0
    for centre in ([0.03, 0.01, -0.02], [0.05, 0.02, 0.0]):
        p = np.asarray(centre) + rng.uniform(-0.01, 0.01, (30, 3))
        hull = ConvexHull(p)
        simplices = hull.simplices.copy()  # not consistently oriented: turn each outward
        a, b, c = (p[simplices[:, i]] for i in range(3))
        inward = np.einsum("ki,ki->k", np.cross(b - a, c - a), hull.equations[:, :3]) < 0
        simplices[inward] = simplices[inward][:, [0, 2, 1]]
        used = np.unique(simplices)
        renumber = np.full(len(p), -1)
        renumber[used] = np.arange(len(used)) + n
        pts.append(p[used])
        tris.append(renumber[simplices])
        n += len(used)
    x0 = np.vstack(pts)
    surfaces = tuple(cavity_surface(f"c{i}", t, x0) for i, t in enumerate(tris))
    return CavityPressureTerm(surfaces), x0


def deformed(x0: np.ndarray, seed: int, amplitude: float = 1e-3) -> np.ndarray:
    return x0 + amplitude * np.random.default_rng(seed).standard_normal(x0.shape)


class Blocks:
    """An Accumulator that keeps what the term adds, per block."""

    def __init__(self, order: int):
        self.order = order
        self.energy = 0.0
        self.vectors: dict[str, np.ndarray] = {}
        self.matrices: dict[str, np.ndarray] = {}

    def add_energy(self, energy: float) -> None:
        self.energy += energy

    def add_element_vectors(self, block: str, element_vectors: np.ndarray) -> None:
        self.vectors[block] = np.array(element_vectors)

    def add_element_matrices(self, block: str, element_matrices: np.ndarray) -> None:
        self.matrices[block] = np.array(element_matrices)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kernel_equals_the_numpy_reference(seed):
    term, x0 = two_cavities(seed)
    assert term.walls is not None and term.use_kernel == HAVE_NUMBA
    x = deformed(x0, seed + 10)
    w = np.random.default_rng(seed).uniform(-3e4, 3e4, len(term.wall_cavity))
    vol, g, H = tri3_wall_values(x, term.walls.triangles, term.wall_cavity, 2, w, 2)
    ref_vol = np.bincount(term.wall_cavity, triangle_volumes(x, term.walls), minlength=2)
    assert np.all(ref_vol > 1e-7)  # both cavities enclose about (1 cm)^3
    np.testing.assert_allclose(vol, ref_vol, rtol=1e-12, atol=0)
    ref_g = term.walls.gradient(x) * w[:, None, None]
    ref_H = term.walls.hessian(x) * w[:, None, None]
    np.testing.assert_allclose(g, ref_g, rtol=0, atol=1e-12 * np.abs(ref_g).max())
    np.testing.assert_allclose(H, ref_H, rtol=0, atol=1e-12 * np.abs(ref_H).max())
    np.testing.assert_array_equal(H, np.transpose(H, (0, 2, 1)))  # exactly symmetric
    # per-triangle volumes (group = the triangle itself) and order 0 / 1 leave the rest alone
    per_tri, g1, H1 = tri3_wall_values(x, term.walls.triangles, np.arange(len(w)), len(w), w, 1)
    ref_tri = triangle_volumes(x, term.walls)
    np.testing.assert_allclose(per_tri, ref_tri, rtol=0, atol=1e-12 * np.abs(ref_tri).max())
    np.testing.assert_array_equal(g1, g)
    assert H1 is None
    v0, g0, H0 = tri3_wall_values(x, term.walls.triangles, term.wall_cavity, 2, w, 0)
    np.testing.assert_array_equal(v0, vol)
    assert g0 is None and H0 is None


def test_uncompiled_kernel_gives_the_compiled_values():
    """The plain-Python body (what runs without numba) computes what the compiled one does."""
    py_func = getattr(tri3_wall_kernel, "py_func", tri3_wall_kernel)
    term, x0 = two_cavities(3)
    assert term.walls is not None
    x, tri, group = deformed(x0, 4), term.walls.triangles, term.wall_cavity
    w = np.linspace(-2.0, 3.0, len(tri))
    vol, g, H = np.zeros(2), np.empty((len(tri), 3, 3)), np.empty((len(tri), 9, 9))
    py_func(x, tri, group, w, 2, vol, g, H)
    ref = tri3_wall_values(x, tri, group, 2, w, 2)
    np.testing.assert_array_equal(vol, ref[0])
    np.testing.assert_array_equal(g, ref[1])
    np.testing.assert_array_equal(H, ref[2])


@pytest.mark.parametrize("order", [0, 1, 2])
def test_term_evaluation_equals_the_numpy_path(order):
    term, x0 = two_cavities(5)
    x = deformed(x0, 6)
    p = np.array([2.5e4, -1.0e4])
    inputs = TermInputs(x=x, u=np.zeros(0), control=Control(p))
    fast, ref = Blocks(order), Blocks(order)
    term.evaluate(inputs, order, "exact", fast)
    term.use_kernel = False
    term.evaluate(inputs, order, "exact", ref)
    term.use_kernel = HAVE_NUMBA
    # the energy -p (V - V0) is the round-off of the volumes times p
    assert abs(fast.energy - ref.energy) <= 1e-12 * float(np.abs(p) @ term.rest_volumes)
    assert abs(ref.energy) > 1e-6 * float(np.abs(p) @ term.rest_volumes)
    assert fast.vectors.keys() == ref.vectors.keys() and fast.matrices.keys() == ref.matrices.keys()
    assert len(fast.vectors) == (order >= 1) and len(fast.matrices) == (order >= 2)
    for k in fast.vectors:
        np.testing.assert_allclose(
            fast.vectors[k], ref.vectors[k], rtol=0, atol=1e-12 * np.abs(ref.vectors[k]).max()
        )
    for k in fast.matrices:
        np.testing.assert_allclose(
            fast.matrices[k], ref.matrices[k], rtol=0, atol=1e-12 * np.abs(ref.matrices[k]).max()
        )
    np.testing.assert_allclose(term.volumes(x), _ref_volumes(term, x), rtol=1e-12, atol=0)


def _ref_volumes(term: CavityPressureTerm, x: np.ndarray) -> np.ndarray:
    assert term.walls is not None
    return np.bincount(term.wall_cavity, triangle_volumes(x, term.walls), minlength=len(term.cavities))


def test_kernel_volume_gradient_and_hessian_match_finite_differences():
    term, x0 = two_cavities(7)
    assert term.walls is not None
    tri, group = term.walls.triangles, term.wall_cavity
    x = deformed(x0, 8)
    w = np.where(group == 0, 1.0, 0.0)  # the derivatives of cavity 0's volume
    _, g, H = tri3_wall_values(x, tri, group, 2, w, 2)
    n = len(x)
    grad = np.zeros((n, 3))
    np.add.at(grad, tri, g)
    hess = np.zeros((3 * n, 3 * n))
    dofs = (3 * tri[:, :, None] + np.arange(3)).reshape(len(tri), 9)
    np.add.at(hess, (dofs[:, :, None], dofs[:, None, :]), H)
    h = 1e-6
    rng = np.random.default_rng(9)
    for k in rng.choice(3 * n, 12, replace=False):
        e = np.zeros(3 * n)
        e[k] = h
        xp, xm = x + e.reshape(n, 3), x - e.reshape(n, 3)
        vp = tri3_wall_values(xp, tri, group, 2, w, 1)
        vm = tri3_wall_values(xm, tri, group, 2, w, 1)
        # V is cubic: its central difference is exact to O(h^2) (~1e-12 relative here)
        dV = (vp[0][0] - vm[0][0]) / (2 * h)
        assert abs(dV - grad.ravel()[k]) <= 1e-6 * np.abs(grad).max()
        # the gradient is quadratic: its central difference is exact up to round-off
        gp, gm = np.zeros((n, 3)), np.zeros((n, 3))
        np.add.at(gp, tri, vp[1])
        np.add.at(gm, tri, vm[1])
        dg = (gp - gm).ravel() / (2 * h)
        np.testing.assert_allclose(hess[:, k], dg, rtol=0, atol=1e-7 * np.abs(hess).max())
    assert np.abs(grad[np.unique(tri[group == 1])]).max() == 0.0  # cavity 1 weighted out


@pytest.mark.parametrize("order", [1, 2], ids=["tri3", "tri6"])
def test_system_pressure_term_kernel_and_numpy_paths_agree(order):
    mesh = block_with_cavity((0.02, 0.02, 0.02), (0.01, 0.01, 0.01), 0.01, order=order)
    law = StableNeoHookean.from_youngs(1e5, 0.4)
    model = Model(
        bodies=(Body("b", mesh, (MaterialAssignment(law, 1100.0),)),), cavities=(Cavity("c", "b", "cavity"),)
    )
    sys_ = System(model)
    term = sys_.cavity_term
    assert term is not None and term.use_kernel == HAVE_NUMBA
    assert term.walls is not None and term.walls.triangles.shape[1] == 3 * order
    x = deformed(sys_.rest_positions, 11, 2e-4)
    control = Control(np.array([3e4]))
    fast = sys_.evaluate_at(x, 2, "exact", control=control, terms=[term])
    term.use_kernel = False
    ref = sys_.evaluate_at(x, 2, "exact", control=control, terms=[term])
    term.use_kernel = HAVE_NUMBA
    assert abs(fast.energy - ref.energy) <= 1e-12 * 3e4 * term.rest_volumes[0]
    np.testing.assert_allclose(fast.g, ref.g, rtol=0, atol=1e-12 * np.abs(ref.g).max())
    np.testing.assert_allclose(fast.H, ref.H, rtol=0, atol=1e-12 * np.abs(ref.H).max())


@pytest.mark.parametrize("subset", [None, [5, 0, 7, 7, 2]])
def test_triangle_values_and_volume_gradients_equal_the_numpy_path(subset):
    term, x0 = two_cavities(12)
    x = deformed(x0, 13)
    fast = term.triangle_values(x, 2, subset)
    fast_blocks = term.volume_gradient_blocks(x)
    term.use_kernel = False
    ref = term.triangle_values(x, 2, subset)
    ref_blocks = term.volume_gradient_blocks(x)
    term.use_kernel = HAVE_NUMBA
    n = len(term.wall_cavity) if subset is None else len(subset)
    for f, r in zip(fast, ref, strict=True):
        assert f is not None and r is not None and len(f) == len(r) == n
        np.testing.assert_allclose(f, r, rtol=0, atol=1e-12 * np.abs(r).max())
    assert [b for b, _ in fast_blocks] == [b for b, _ in ref_blocks] == ["cavity_walls"] * 2
    for (_, f), (_, r) in zip(fast_blocks, ref_blocks, strict=True):
        np.testing.assert_allclose(f, r, rtol=0, atol=1e-12 * np.abs(r).max())
    assert term.triangle_values(x, 0, subset)[1:] == (None, None)


def test_quadrature_kernel_equals_the_numpy_reference_on_6_node_walls():
    mesh = block_with_cavity((0.02, 0.02, 0.02), (0.01, 0.01, 0.01), 0.01, order=2)
    law = StableNeoHookean.from_youngs(1e5, 0.4)
    model = Model(
        bodies=(Body("b", mesh, (MaterialAssignment(law, 1100.0),)),), cavities=(Cavity("c", "b", "cavity"),)
    )
    term = System(model).cavity_term
    assert term is not None and term.walls is not None and term.walls.triangles.shape[1] == 6
    walls = term.walls
    x = deformed(mesh.points + 0.03, 14, 3e-4)  # off the origin, curved mid-edge nodes
    rule = (walls.N, walls.dxi, walls.deta, walls.w)
    assert len(walls.w) > 1  # a true quadrature (degree 4), not the one-point rule
    w = np.random.default_rng(15).uniform(-3e4, 3e4, len(walls.triangles))
    k = len(walls.triangles)
    vol, g, H = quad_wall_values(x, walls.triangles, np.arange(k), k, w, 2, rule)
    ref_vol = triangle_volumes(x, walls)
    ref_g = walls.gradient(x) * w[:, None, None]
    ref_H = walls.hessian(x) * w[:, None, None]
    np.testing.assert_allclose(vol, ref_vol, rtol=0, atol=1e-12 * np.abs(ref_vol).max())
    np.testing.assert_allclose(g, ref_g, rtol=0, atol=1e-12 * np.abs(ref_g).max())
    np.testing.assert_allclose(H, ref_H, rtol=0, atol=1e-12 * np.abs(ref_H).max())
    np.testing.assert_allclose(H, np.transpose(H, (0, 2, 1)), rtol=0, atol=1e-13 * np.abs(H).max())
    total = quad_wall_values(x, walls.triangles, np.zeros(k, np.int64), 1, w, 0, rule)[0]
    np.testing.assert_allclose(total, [ref_vol.sum()], rtol=1e-12)
    assert total[0] > 0.5e-6  # the 1 cm cube cavity, slightly deformed
    py_func = getattr(quad_wall_kernel, "py_func", quad_wall_kernel)
    vp, gp, Hp = np.zeros(3), np.empty((3, 6, 3)), np.empty((3, 18, 18))
    py_func(x, walls.triangles[:3], np.arange(3), w[:3], *rule, 2, vp, gp, Hp)
    np.testing.assert_allclose(vp, vol[:3], rtol=1e-14)
    np.testing.assert_allclose(gp, g[:3], rtol=0, atol=1e-14 * np.abs(g).max())
    np.testing.assert_allclose(Hp, H[:3], rtol=0, atol=1e-14 * np.abs(H).max())


def test_6_node_triangle_values_and_volume_gradients_equal_the_numpy_path():
    mesh = block_with_cavity((0.02, 0.02, 0.02), (0.01, 0.01, 0.01), 0.01, order=2)
    law = StableNeoHookean.from_youngs(1e5, 0.4)
    model = Model(
        bodies=(Body("b", mesh, (MaterialAssignment(law, 1100.0),)),), cavities=(Cavity("c", "b", "cavity"),)
    )
    term = System(model).cavity_term
    assert term is not None
    x = deformed(mesh.points, 16, 3e-4)
    fast = (*term.triangle_values(x, 2, [3, 1, 4]), term.volume_gradient_blocks(x)[0][1], term.volumes(x))
    term.use_kernel = False
    ref = (*term.triangle_values(x, 2, [3, 1, 4]), term.volume_gradient_blocks(x)[0][1], term.volumes(x))
    term.use_kernel = HAVE_NUMBA
    for f, r in zip(fast, ref, strict=True):
        assert f is not None and r is not None and f.shape == r.shape
        np.testing.assert_allclose(f, r, rtol=0, atol=1e-12 * np.abs(r).max())
