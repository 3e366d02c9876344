"""Reduced assembly: element-to-CSR maps, tie condensation, pattern, determinism, fallback.

The reference is the definition H_red = T^T H_full T, g_red = T^T g_full with H_full and
g_full assembled in full DOFs by SciPy's COO summation (independent of the maps), and for the
pattern the structural product of T^T, the element incidence and T.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from softquad.constraints.dofmap import SlaveRelation, build_dofmap
from softquad.errors import SoftquadError
from softquad.fem import kernels
from softquad.fem.assembly import ReducedAssembler, scatter_operators
from softquad.fem.elastic import element_values_numpy
from softquad.fem.kinematics import ElementKinematics, element_dofs, element_kinematics
from softquad.fem.locate import interpolation_weights
from softquad.materials import Corotational, StableNeoHookean
from softquad.mesh import to_tet10
from softquad.mesh.generate import box_mesh

needs_numba = pytest.mark.skipif(not kernels.HAVE_NUMBA, reason="numba kernels disabled")


def tied_problem(quadratic: bool):
    """Two boxes side by side: the right one (finer, body B) has its x_min face nodes tied into
    the left one's tets (embedded, 4 or 10 masters, some weights exactly 0 on shared faces);
    the left box is clamped at x = 0 and one right-box node has its z fixed."""
    left = box_mesh((1.0, 1.0, 1.0), (2, 2, 2))
    right = box_mesh((1.0, 1.0, 1.0), (3, 3, 3), origin=(1.0, 0.0, 0.0))
    if quadratic:
        left, right = to_tet10(left), to_tet10(right)
    nl = left.n_nodes
    points = np.vstack([left.points, right.points])
    slaves = right.node_sets["x_min"]
    masters, weights = interpolation_weights(left.points, left.tets, right.points[slaves], what="tied node")
    relation = SlaveRelation(slaves + nl, masters, weights)
    fixed = np.concatenate(
        [(3 * left.node_sets["x_min"][:, None] + np.arange(3)).ravel(), [3 * (nl + 7) + 2]]
    )
    dofmap = build_dofmap(len(points), fixed, [relation])
    kin = {
        "left": element_kinematics(points, left.tets),
        "right": element_kinematics(points, right.tets + nl),
    }
    return points, dofmap, kin, weights


def full_matrix(n_full, dofs, K):
    m, nd = dofs.shape
    r = np.repeat(dofs, nd, axis=1).ravel()
    c = np.tile(dofs, (1, nd)).ravel()
    return sp.coo_matrix((K.ravel(), (r, c)), shape=(n_full, n_full)).tocsr()


def reference(dofmap, blocks, Ks, gs):
    T = dofmap.T
    H = sum(full_matrix(dofmap.n_full, blocks[b], Ks[b]) for b in blocks)
    g = sum(
        np.bincount(blocks[b].ravel(), gs[b].reshape(len(blocks[b]), -1).ravel(), dofmap.n_full)
        for b in blocks
    )
    return (T.T @ H @ T).toarray(), T.T @ g


@pytest.mark.parametrize("quadratic", [False, True])
def test_element_matrices_and_vectors_condense_to_TtHT(quadratic):
    points, dofmap, kin, weights = tied_problem(quadratic)
    assert np.any(weights == 0.0) and np.any((weights > 0) & (weights < 1))
    blocks = {name: element_dofs(k.nodes) for name, k in kin.items()}
    asm = ReducedAssembler(dofmap, blocks)
    rng = np.random.default_rng(0)
    Ks, gs = {}, {}
    for name, d in blocks.items():
        A = rng.standard_normal((len(d), d.shape[1], d.shape[1]))
        Ks[name] = A + A.transpose(0, 2, 1)
        gs[name] = rng.standard_normal((len(d), d.shape[1] // 3, 3))
    H_ref, g_ref = reference(dofmap, blocks, Ks, gs)
    data, grad = np.zeros(asm.nnz), np.zeros(asm.n)
    for name in blocks:
        asm.add_element_matrices(name, Ks[name], data)
        asm.add_element_vectors(name, gs[name], grad)
    scale = np.abs(H_ref).max()
    assert np.abs(asm.csr(data).toarray() - H_ref).max() <= 1e-13 * scale
    assert np.abs(grad - g_ref).max() <= 1e-13 * np.abs(g_ref).max()
    # the former API, and the sparse-operator (NumPy) path built from the same maps
    for name in blocks:
        S, R = scatter_operators(asm.maps[name], asm.nnz, asm.n)
        a = asm.matrix_data(name, Ks[name])
        assert np.abs(S @ Ks[name].ravel() - a).max() <= 1e-13 * np.abs(a).max()
        v = asm.vector(name, gs[name])
        assert np.abs(R @ gs[name].ravel() - v).max() <= 1e-13 * np.abs(v).max()


@pytest.mark.parametrize("quadratic", [False, True])
def test_the_pattern_is_exactly_the_structure_of_TtKT(quadratic):
    points, dofmap, kin, _ = tied_problem(quadratic)
    blocks = {name: element_dofs(k.nodes) for name, k in kin.items()}
    asm = ReducedAssembler(dofmap, blocks)
    T = dofmap.T.copy()
    T.eliminate_zeros()
    Tb = (T != 0).astype(np.int64)
    ones = {b: np.ones((len(d), d.shape[1], d.shape[1])) for b, d in blocks.items()}
    Kb = sum(full_matrix(dofmap.n_full, blocks[b], ones[b]) for b in blocks)
    S = (Tb.T @ (Kb != 0).astype(np.int64) @ Tb + sp.eye(dofmap.n_reduced, dtype=np.int64)).tocsr()
    S.sort_indices()
    assert asm.nnz == S.nnz
    assert np.array_equal(asm.indptr, S.indptr) and np.array_equal(asm.indices, S.indices)
    # and with zero tie weights kept, the pattern would be strictly denser
    Tz = (dofmap.T.astype(bool)).astype(np.int64)
    Tz.data[:] = 1
    dense = Tz.T @ (Kb != 0).astype(np.int64) @ Tz + sp.eye(dofmap.n_reduced, dtype=np.int64)
    assert dense.nnz > S.nnz


@pytest.mark.parametrize("quadratic", [False, True])
@pytest.mark.parametrize("project", [False, True])
def test_fused_assembly_matches_reference(quadratic, project):
    points, dofmap, kin, _ = tied_problem(quadratic)
    blocks = {name: element_dofs(k.nodes) for name, k in kin.items()}
    asm = ReducedAssembler(dofmap, blocks)
    laws = {"left": StableNeoHookean(2.4e5, 1e5), "right": Corotational(3e5, 2e5)}
    x = points + 0.08 * np.random.default_rng(2).standard_normal(points.shape)
    Ks, gs, E_ref = {}, {}, 0.0
    for name in blocks:
        E, gs[name], Ks[name] = element_values_numpy(laws[name], x, kin[name], 2, project)
        E_ref += E.sum()
    H_ref, g_ref = reference(dofmap, blocks, Ks, gs)
    data, grad = np.zeros(asm.nnz), np.zeros(asm.n)
    E = sum(asm.assemble_block(n, laws[n], x, kin[n], 2, project, grad, data) for n in blocks)
    assert abs(E - E_ref) <= 1e-13 * abs(E_ref)
    assert np.abs(grad - g_ref).max() <= 1e-12 * np.abs(g_ref).max()
    assert np.abs(asm.csr(data).toarray() - H_ref).max() <= 1e-12 * np.abs(H_ref).max()
    g1 = np.zeros(asm.n)
    E1 = sum(asm.assemble_block(n, laws[n], x, kin[n], 1, project, g1) for n in blocks)
    assert E1 == E and np.array_equal(g1, grad)


def test_reduced_gradient_and_hessian_are_derivatives_of_the_energy():
    """Finite differences on the reduced unknowns through u_full = T u_red (central, h^2)."""
    points, dofmap, kin, _ = tied_problem(False)
    blocks = {name: element_dofs(k.nodes) for name, k in kin.items()}
    asm = ReducedAssembler(dofmap, blocks)
    laws = {"left": StableNeoHookean(2.4e5, 1e5), "right": Corotational(3e5, 2e5)}
    rng = np.random.default_rng(5)
    u0 = 0.03 * rng.standard_normal(asm.n)

    def evaluate(u, order):
        x = points + dofmap.expand(u).reshape(-1, 3)
        g, H = np.zeros(asm.n), np.zeros(asm.nnz)
        E = sum(asm.assemble_block(n, laws[n], x, kin[n], order, False, g, H) for n in blocks)
        return E, g, asm.csr(H)

    E0, g0, H0 = evaluate(u0, 2)
    d = rng.standard_normal(asm.n)
    h = 1e-6
    dE = (evaluate(u0 + h * d, 0)[0] - evaluate(u0 - h * d, 0)[0]) / (2 * h)
    assert abs(dE - g0 @ d) <= 1e-6 * abs(g0 @ d)
    dg = (evaluate(u0 + h * d, 1)[1] - evaluate(u0 - h * d, 1)[1]) / (2 * h)
    assert np.linalg.norm(dg - H0 @ d) <= 1e-6 * np.linalg.norm(H0 @ d)


def test_element_subsets_and_shape_errors():
    points, dofmap, kin, _ = tied_problem(False)
    blocks = {name: element_dofs(k.nodes) for name, k in kin.items()}
    asm = ReducedAssembler(dofmap, blocks)
    nd = blocks["right"].shape[1]
    K = np.random.default_rng(1).standard_normal((len(blocks["right"]), nd, nd))
    sub = np.array([3, 0, 40])
    a = np.zeros(asm.nnz)
    asm.add_element_matrices("right", K[sub], a, elements=sub)
    Kz = np.zeros_like(K)
    Kz[sub] = K[sub]
    assert np.abs(a - asm.matrix_data("right", Kz)).max() <= 1e-14 * np.abs(a).max()
    g = np.zeros(asm.n)
    asm.add_element_vectors("right", K[sub, 0], g, elements=sub)
    assert np.abs(g - asm.vector("right", Kz[:, 0])).max() <= 1e-14 * np.abs(g).max()
    with pytest.raises(SoftquadError, match="no element block named"):
        asm.vector("nope", K[:, 0])
    with pytest.raises(SoftquadError, match="expected"):
        asm.add_element_matrices("right", K[:, :3, :3], np.zeros(asm.nnz))
    bad = ElementKinematics(kin["left"].nodes[:5], kin["left"].grads[:5], kin["left"].weights[:5], None)
    with pytest.raises(SoftquadError, match="do not match"):
        asm.assemble_block("left", StableNeoHookean(1e5, 0.0), points, bad, 0, False)


def test_assembly_is_bitwise_reproducible():
    """Two assemblers built from the same input, fed in a different call order, give the same
    bits (fixed summation order per entry, energy summed after the kernel)."""
    points, dofmap, kin, _ = tied_problem(True)
    blocks = {name: element_dofs(k.nodes) for name, k in kin.items()}
    laws = {"left": StableNeoHookean(2.4e5, 1e5), "right": Corotational(3e5, 2e5)}
    x = points + 0.05 * np.random.default_rng(4).standard_normal(points.shape)
    results = []
    for names in (["left", "right"], ["left", "right"]):
        asm = ReducedAssembler(dofmap, blocks)
        g, H = np.zeros(asm.n), np.zeros(asm.nnz)
        asm.assemble_block("left", laws["left"], x, kin["left"], 0, False)  # interleaved other calls
        E = [asm.assemble_block(n, laws[n], x, kin[n], 2, True, g, H) for n in names]
        results.append((E, g, H))
    (E0, g0, H0), (E1, g1, H1) = results
    assert E0 == E1 and np.array_equal(g0, g1) and np.array_equal(H0, H1)


def test_numpy_fallback_without_numba():
    """SOFTQUAD_NO_NUMBA=1: the same maps drive sparse operators and the material laws."""
    code = (
        "import sys; sys.path.insert(0, HERE)\n"
        "import numpy as np\n"
        "from test_assembly import tied_problem, reference\n"
        "from softquad.fem import kernels\n"
        "from softquad.fem.assembly import ReducedAssembler\n"
        "from softquad.fem.elastic import element_values_numpy\n"
        "from softquad.fem.kinematics import element_dofs\n"
        "from softquad.materials import StableNeoHookean\n"
        "assert not kernels.HAVE_NUMBA\n"
        "points, dofmap, kin, _ = tied_problem(False)\n"
        "blocks = {n: element_dofs(k.nodes) for n, k in kin.items()}\n"
        "asm = ReducedAssembler(dofmap, blocks)\n"
        "law = StableNeoHookean(2.4e5, 1e5)\n"
        "x = points + 0.05 * np.random.default_rng(2).standard_normal(points.shape)\n"
        "Ks, gs = {}, {}\n"
        "g, H = np.zeros(asm.n), np.zeros(asm.nnz)\n"
        "for n in blocks:\n"
        "    _, gs[n], Ks[n] = element_values_numpy(law, x, kin[n], 2, True)\n"
        "    asm.assemble_block(n, law, x, kin[n], 2, True, g, H)\n"
        "H_ref, g_ref = reference(dofmap, blocks, Ks, gs)\n"
        "assert np.abs(asm.csr(H).toarray() - H_ref).max() <= 1e-13 * np.abs(H_ref).max()\n"
        "assert np.abs(g - g_ref).max() <= 1e-13 * np.abs(g_ref).max()\n"
        "print('ok')\n"
    ).replace("HERE", repr(str(Path(__file__).parent)), 1)
    env = dict(os.environ, SOFTQUAD_NO_NUMBA="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_sorted_unique_is_numpys_unique():
    """The assembler's pattern keys go through csr_map.sorted_unique (one sort and a mask,
    instead of NumPy 2.4's slow hash path): the same values, ascending, for any integer input."""
    from softquad.fem.csr_map import sorted_unique

    rng = np.random.default_rng(3)
    for n, hi in ((0, 5), (1, 5), (7, 3), (10_000, 50), (200_000, 10**12)):
        x = rng.integers(-hi, hi, size=n).astype(np.int64)
        got = sorted_unique(x)
        np.testing.assert_array_equal(got, np.unique(x))
        assert got.dtype == np.int64
    np.testing.assert_array_equal(sorted_unique(np.array([[3, 1], [3, 2]])), [1, 2, 3])
