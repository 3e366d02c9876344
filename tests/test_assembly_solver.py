"""The reduced systems through the sparse direct solvers: correctness, SPD failure, and
bit-for-bit reproducibility of PARDISO (issue 9 item 8: MKL's conditional numerical
reproducibility must be on by default)."""

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from softquad.fem.assembly import ReducedAssembler
from softquad.fem.kinematics import element_dofs
from softquad.materials import Corotational, StableNeoHookean
from softquad.solvers.linear import NotPositiveDefinite, ScipyLU, make_linear_solver, pardiso_available

needs_pardiso = pytest.mark.skipif(not pardiso_available(), reason="pypardiso (MKL) not installed")


def spd_system(quadratic=False, seed=2):
    """The tied two-box problem of test_assembly, projected Hessian (SPD: clamped) and a
    gradient as right-hand side."""
    sys.path.insert(0, str(Path(__file__).parent))
    from test_assembly import tied_problem

    points, dofmap, kin, _ = tied_problem(quadratic)
    blocks = {name: element_dofs(k.nodes) for name, k in kin.items()}
    asm = ReducedAssembler(dofmap, blocks)
    laws = {"left": StableNeoHookean(2.4e5, 1e5), "right": Corotational(3e5, 2e5)}
    x = points + 0.05 * np.random.default_rng(seed).standard_normal(points.shape)
    g, H = np.zeros(asm.n), np.zeros(asm.nnz)
    for n in blocks:
        asm.assemble_block(n, laws[n], x, kin[n], 2, True, g, H)
    return asm, H, g


def misaligned(a: np.ndarray, offset: int) -> np.ndarray:
    """A copy of a whose data starts `offset` float64 past a fresh allocation."""
    buf = np.empty(a.size + offset)
    out = buf[offset : offset + a.size].reshape(a.shape)
    out[...] = a
    return out


@pytest.mark.parametrize("backend", ["pardiso", "scipy"])
def test_solvers_solve_the_reduced_system(backend):
    if backend == "pardiso" and not pardiso_available():
        pytest.skip("pypardiso not installed")
    asm, H, g = spd_system(quadratic=True)
    lin = make_linear_solver(asm, backend)
    lin.factor(H)
    x = lin.solve(g)
    A = asm.csr(H)
    assert np.linalg.norm(A @ x - g) <= 1e-10 * np.linalg.norm(g)
    X = lin.solve(np.column_stack([g, 2 * g]))  # several right-hand sides
    assert np.allclose(X[:, 1], 2 * X[:, 0], rtol=1e-12, atol=0)


@needs_pardiso
def test_pardiso_refuses_an_indefinite_matrix():
    asm, H, _ = spd_system()
    lin = make_linear_solver(asm, "pardiso")
    with pytest.raises(NotPositiveDefinite):
        lin.factor(-H)
    lin.factor(H)  # and recovers on the next (SPD) matrix
    with pytest.raises(NotPositiveDefinite):
        ScipyLU(asm.indptr, asm.indices, asm.upper, asm.n).factor(0 * H)


@needs_pardiso
def test_pardiso_is_bitwise_reproducible_across_fresh_solvers_and_alignments():
    asm, H, g = spd_system(quadratic=True)
    results = []
    for offset in (0, 1, 3):  # the inputs' alignment is what varied between runs
        lin = make_linear_solver(asm, "pardiso")
        assert lin.reproducibility["reproducible"], lin.reproducibility
        lin.factor(misaligned(H, offset))
        results.append(lin.solve(misaligned(g, offset)).tobytes())
        lin.release()
    assert results[0] == results[1] == results[2]


_SOLVE_SCRIPT = """
import sys, hashlib
sys.path.insert(0, {here!r})
from test_assembly_solver import spd_system
from softquad.solvers.linear import make_linear_solver
asm, H, g = spd_system(quadratic=True)
lin = make_linear_solver(asm, "pardiso")
lin.factor(H)
print(hashlib.sha256(lin.solve(g).tobytes()).hexdigest())
"""


@needs_pardiso
def test_pardiso_gives_the_same_bits_in_separate_processes():
    here = str(Path(__file__).parent)
    digests = set()
    for _ in range(2):
        script = _SOLVE_SCRIPT.format(here=here)
        out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        digests.add(out.stdout.strip().splitlines()[-1])
    asm, H, g = spd_system(quadratic=True)
    lin = make_linear_solver(asm, "pardiso")
    lin.factor(H)
    digests.add(hashlib.sha256(lin.solve(g).tobytes()).hexdigest())
    assert len(digests) == 1


def laplacian_3d(m: int):
    """The 7-point Laplacian of an m^3 grid plus the identity (SPD), as CSR arrays."""
    import scipy.sparse as sp

    d = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(m, m))
    eye = sp.identity(m)
    A = (
        sp.kron(sp.kron(d, eye), eye) + sp.kron(sp.kron(eye, d), eye) + sp.kron(sp.kron(eye, eye), d)
        + sp.identity(m**3)
    ).tocsr()  # fmt: skip
    A.sort_indices()
    return A


@needs_pardiso
@pytest.mark.parametrize("m", [6, 22])  # 216 unknowns (one MKL thread), 10648 (mkl_threads())
def test_pardiso_two_level_mode_solves_and_repeats_its_bits(m):
    from softquad.solvers.linear import PardisoSPD

    A = laplacian_3d(m)
    rows = np.repeat(np.arange(A.shape[0]), np.diff(A.indptr))
    upper = np.flatnonzero(A.indices >= rows)
    b = np.random.default_rng(4).standard_normal(A.shape[0])
    bits = []
    for _ in range(2):
        lin = PardisoSPD(A.indptr, A.indices, upper, A.shape[0])
        assert lin._iparm[23] == 1  # iparm(24) = 1: two-level factorisation
        lin.factor(A.data)
        x = lin.solve(b)
        assert np.linalg.norm(A @ x - b) <= 1e-12 * np.linalg.norm(b)
        B = np.column_stack([b, -3 * b])  # several right-hand sides at once
        X = lin.solve(B)
        assert np.linalg.norm(A @ X - B, axis=0) == pytest.approx(
            0.0, abs=1e-12 * np.linalg.norm(B, axis=0).max()
        )
        bits.append(x.tobytes())
        lin.release()
    assert bits[0] == bits[1]
    # The Newton fallbacks rely on the SPD check: one eigenvalue just below zero must still
    # be refused in this mode (A's smallest eigenvalue is 1 + 6 (1 - cos(pi / (m + 1)))).
    lam_min = 1.0 + 6.0 * (1.0 - np.cos(np.pi / (m + 1)))
    shifted = A.data - np.where(A.indices == rows, lam_min + 1e-3, 0.0)
    lin = PardisoSPD(A.indptr, A.indices, upper, A.shape[0])
    with pytest.raises(NotPositiveDefinite):
        lin.factor(shifted)
    lin.factor(A.data)  # and recovers
    assert np.linalg.norm(A @ lin.solve(b) - b) <= 1e-12 * np.linalg.norm(b)
