"""The held factor that follows the rotations (system.node_rotations, solvers.rotated_factor) and
the checked float32 factorisation (solvers.mixed_precision), issue 11.

What is asserted: the per-node rotations are those of a rigid motion exactly; frame
indifference makes the rotated held factor an exact inverse of the rotated body's tangent; a
float32 factor solves to its stated accuracy and falls back to float64 where it does not
serve, on the rule the module states; with both in the hold policy the converged states are
the reference ones to 1e-6, and on a swinging beam following the rotation takes fewer
factorisations and iterations than not (counted, never timed).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from softquad.errors import SoftquadError
from softquad.integrators import ImplicitEuler
from softquad.materials import Corotational, StableNeoHookean
from softquad.mesh.generate import box_mesh
from softquad.model.model import Body, Fixed, MaterialAssignment, Model
from softquad.model.state import Control
from softquad.solvers import mixed_precision
from softquad.solvers.linear import NotPositiveDefinite, make_linear_solver, pardiso_available
from softquad.solvers.mixed_precision import MAX_FAILURES, MAX_RESIDUAL, CheckedSinglePrecision
from softquad.solvers.newton import HOLD_ACROSS_STEPS, NewtonOptions
from softquad.solvers.rotated_factor import rotated_solve
from softquad.system import System
from softquad.system.node_rotations import NodeRotations

sys.path.insert(0, str(Path(__file__).parent))
from test_assembly_solver import spd_system  # noqa: E402

BACKENDS = ["scipy", *(["pardiso"] if pardiso_available() else [])]
HOLD = NewtonOptions(**HOLD_ACROSS_STEPS)


def beam_system(law=None, gravity=(0.0, 0.0, -9.81), fixed_components=(0, 1, 2)) -> System:
    """A 150 x 6 x 6 mm beam clamped at x = 0 (a slender, soft part that swings under gravity)."""
    mesh = box_mesh((0.15, 0.006, 0.006), (30, 2, 2))
    law = law or StableNeoHookean.from_youngs(2e6, 0.3)
    return System(
        Model(
            bodies=(Body("b", mesh, (MaterialAssignment(law, 1000.0),)),),
            fixed=(Fixed("b", mesh.node_sets["x_min"], fixed_components),),
            gravity=np.array(gravity),
        )
    )


def swing(system: System, options: NewtonOptions, steps: int = 30):
    integ = ImplicitEuler(newton=options, predictor="acceleration")
    state, reports = system.rest_state(), []
    for _ in range(steps):
        state, rep = integ.step(system, state, Control(np.zeros(0)), 0.01)
        rep.raise_for_status()
        reports.append(rep)
    return state, reports


# ---------------------------------------------------------------------- node rotations
def test_node_rotations_of_a_rigid_motion_are_that_rotation():
    s = beam_system()
    nr = s.node_rotations
    assert nr is not None and nr.n_unknowns == s.dofmap.n_reduced
    rng = np.random.default_rng(3)
    X = s.rest_positions + 1e-3 * rng.standard_normal(s.rest_positions.shape)  # a deformed anchor
    Q = Rotation.from_rotvec([0.4, -0.3, 1.1]).as_matrix()
    R = nr.rotations(X, X @ Q.T + [0.01, -0.02, 0.03])
    assert np.abs(R - Q.ravel()).max() <= 1e-12
    assert np.abs(nr.rotations(X, X) - np.eye(3).ravel()).max() <= 1e-12
    v = rng.standard_normal(nr.n_unknowns)
    assert np.allclose(nr.rotate(R, v), (v.reshape(-1, 3) @ Q.T).ravel(), rtol=0, atol=1e-14)
    assert np.allclose(nr.rotate(R, nr.rotate(R, v), transpose=True), v, rtol=0, atol=1e-14)


def test_node_rotations_need_whole_nodes():
    """A node fixed in z only leaves x and y free: no 3x3 block per node, so no rotations
    (and Newton runs without them)."""
    s = beam_system(fixed_components=(2,), gravity=(0.0, 0.0, 0.0))
    assert s.node_rotations is None
    assert NodeRotations.build(np.array([0, 1, 2, 4, 5, 6]), [np.array([[0, 1, 2, 3]])], 4) is None


def test_rotated_held_factor_inverts_the_rotated_tangent():
    """Frame indifference: H(Q x) = Q H(x) Q^T on every free node (all rotated by Q), so
    R P^-1 R^T with P = H(x) and the nodes' R = Q is H(Q x)^-1."""
    law = Corotational.from_youngs(1e6, 0.3)
    s = beam_system(law)
    rng = np.random.default_rng(5)
    x0 = s.rest_positions + 2e-4 * rng.standard_normal(s.rest_positions.shape)
    Q = Rotation.from_rotvec([0.2, 0.5, -0.3]).as_matrix()
    x1 = x0 @ Q.T
    H0, H1 = (s.assembler.csr(s.evaluate_at(x, 2).H) for x in (x0, x1))
    solver = make_linear_solver(s.assembler, "scipy")
    solver.factor(s.evaluate_at(x0, 2).H)
    R = s.node_rotations.rotations(x0, x1)
    v = rng.standard_normal(s.dofmap.n_reduced)
    assert np.linalg.norm(rotated_solve(solver.solve, R)(H1 @ v) - v) <= 1e-8 * np.linalg.norm(v)
    assert np.linalg.norm(solver.solve(H1 @ v) - v) > 0.1 * np.linalg.norm(v)  # unrotated: stale
    assert np.allclose(H0 @ v, H0.T @ v)


# ------------------------------------------------------------------ float32 factorisation
@pytest.mark.parametrize("backend", BACKENDS)
def test_single_precision_factor_solves_to_float32_accuracy(backend):
    asm, H, g = spd_system(quadratic=True)
    lin = make_linear_solver(asm, backend, "single")
    assert isinstance(lin, CheckedSinglePrecision) and lin.name == f"{backend}-single"
    lin.factor(H)
    assert lin.active_precision == "single" and lin.last_residual <= MAX_RESIDUAL
    A = asm.csr(H)
    x = lin.solve(g)
    assert x.dtype == np.float64
    r = np.linalg.norm(A @ x - g) / np.linalg.norm(g)
    assert 1e-12 < r <= 1e-3  # float32 round-off, not float64's
    X = lin.solve(np.column_stack([g, 2 * g]))
    assert np.allclose(X[:, 1], 2 * X[:, 0], rtol=1e-6)
    with pytest.raises(SoftquadError, match="precision"):
        make_linear_solver(asm, backend, "half")


class FakeSingle:
    """A float32 solver that fails: raises (not positive definite) or solves badly."""

    def __init__(self, mode: str):
        self.mode, self.calls = mode, 0

    def factor(self, data):
        self.calls += 1
        if self.mode == "raise":
            raise NotPositiveDefinite("fake")

    def solve(self, rhs):
        return 0.5 * rhs  # relative residual about 1: far above MAX_RESIDUAL


@pytest.mark.parametrize("mode", ["raise", "inaccurate"])
def test_single_precision_falls_back_to_double_and_then_stays_there(mode):
    asm, H, g = spd_system()
    fake = FakeSingle(mode)
    made: list[str] = []

    def make(precision):
        made.append(precision)
        return fake if precision == "single" else make_linear_solver(asm, "scipy")

    lin = CheckedSinglePrecision(make, asm.indptr, asm.indices, asm.n, "scipy")
    A = asm.csr(H)
    for k in range(MAX_FAILURES + 2):
        lin.factor(H)
        assert lin.active_precision == "double" and lin.generation == k + 1
        assert np.linalg.norm(A @ lin.solve(g) - g) <= 1e-10 * np.linalg.norm(g)
    assert fake.calls == MAX_FAILURES  # then float32 is not tried any more
    assert lin.fallbacks == MAX_FAILURES + 2 and made == ["single", "double"]


def test_single_precision_check_rejects_an_ill_conditioned_matrix(monkeypatch):
    """With the threshold at 0 no float32 factor passes: the real check (a solve of b = A v)
    sends every factorisation to float64, whose solve is exact to float64 round-off."""
    monkeypatch.setattr(mixed_precision, "MAX_RESIDUAL", 0.0)
    asm, H, g = spd_system()
    lin = make_linear_solver(asm, "scipy", "single")
    lin.factor(H)
    assert lin.active_precision == "double" and lin.last_residual > 0
    assert np.linalg.norm(asm.csr(H) @ lin.solve(g) - g) <= 1e-10 * np.linalg.norm(g)


# ------------------------------------------------------------------------- Newton runs
def test_following_the_rotation_cuts_factorisations_on_a_swinging_beam():
    s = beam_system()
    plain = dataclasses.replace(HOLD, rotate_factor=False)
    ref, _ = swing(s, NewtonOptions(reuse_factor=False, krylov=False))
    results = {}
    for name, opts in {
        "plain": plain,
        "rotated": HOLD,
        "rotated double": dataclasses.replace(HOLD, factor_precision="double"),
    }.items():
        state, reps = swing(s, opts)
        scale = np.abs(ref.positions - s.rest_positions).max()
        assert scale > 0.01  # m: the tip fell
        assert np.abs(state.positions - ref.positions).max() <= 1e-6 * scale
        assert all(r.residual <= r.tolerance for r in reps)
        results[name] = (sum(r.factorizations for r in reps), sum(r.iterations for r in reps))
    print(results)
    for name in ("rotated", "rotated double"):
        assert results[name][0] < results["plain"][0]
        assert results[name][1] < results["plain"][1]


def test_hold_policy_without_node_rotations_gives_the_reference_states():
    """A roller at the free end (z fixed only) leaves its nodes partly free: no node
    rotations, and the hold policy's chord steps run unrotated to the same states."""
    mesh = box_mesh((0.15, 0.006, 0.006), (30, 2, 2))
    law = StableNeoHookean.from_youngs(2e6, 0.3)
    s = System(
        Model(
            bodies=(Body("b", mesh, (MaterialAssignment(law, 1000.0),)),),
            fixed=(Fixed("b", mesh.node_sets["x_min"]), Fixed("b", mesh.node_sets["x_max"], (2,))),
            gravity=np.array([0.0, -9.81, 0.0]),
        )
    )
    assert s.node_rotations is None
    ref, _ = swing(s, NewtonOptions(reuse_factor=False, krylov=False), steps=10)
    state, reps = swing(s, HOLD, steps=10)
    scale = np.abs(ref.positions - s.rest_positions).max()
    assert scale > 1e-3
    assert np.abs(state.positions - ref.positions).max() <= 1e-6 * scale
    assert sum(r.factorizations for r in reps) < len(reps)


def test_plant_sensitivities_use_a_float64_solver_under_the_hold_policy():
    """The hold policy factors in float32, but a plant's pressure sensitivities and cavity
    compliances (limit points) need exact solves: they get a float64 solver, and the same
    sensitivities as a plant on the float64 per-step policy (NewtonOptions())."""
    from test_speed3_hold import block_model

    from softquad.plants.fem import FemPlant
    from softquad.solvers.sensitivity import pressure_sensitivity

    system = System(block_model())
    held = FemPlant(system, ImplicitEuler(newton=HOLD))
    default = FemPlant(system, ImplicitEuler(newton=NewtonOptions()))
    assert held.integrator.solver(system).precision == "single"
    assert not isinstance(held.exact_solver(), CheckedSinglePrecision)
    assert default.exact_solver() is default.integrator.solver(system)
    state, control = system.rest_state(), Control(np.array([5e3]))
    S_held = pressure_sensitivity(system, state, control, held.exact_solver())
    S_default = pressure_sensitivity(system, state, control, default.exact_solver())
    assert np.abs(S_held - S_default).max() <= 1e-12 * np.abs(S_default).max()
