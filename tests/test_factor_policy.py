"""The Newton factor policy (solvers.newton "Fewer factorisations", solvers.krylov): chord
iterations with the held factorisation, PCG on the current tangent preconditioned by it, and
refactorisation when neither contracts. Every policy uses the same convergence test, so the
converged states must agree to the Newton tolerance; what changes is how many factorisations
a step needs (counted here, never timed).

Scene: the 30 mm soft cube with a 15 mm cavity of test_engine_integrators (clamped at z = 0,
Stable Neo-Hookean E = 100 kPa, nu = 0.3), inflated by a pressure ramp under implicit Euler.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from softquad.integrators import ImplicitEuler
from softquad.materials import StableNeoHookean
from softquad.mesh.generate import block_with_cavity
from softquad.model.model import Body, Cavity, Fixed, MaterialAssignment, Model
from softquad.model.state import Control
from softquad.physics.inertia import InertiaTerm
from softquad.physics.term import TermInputs
from softquad.solvers.krylov import krylov_direction, preconditioned_cg
from softquad.solvers.newton import NewtonOptions
from softquad.system import System

SNH = StableNeoHookean.from_youngs(1e5, 0.3)
#: Every shortcut off: one factorisation per Newton iteration (the reference).
DIRECT = NewtonOptions(reuse_factor=False, krylov=False)
#: The default policy (see NewtonOptions).
DEFAULT = NewtonOptions()


@pytest.fixture(scope="module")
def block_system():
    mesh = block_with_cavity((0.03, 0.03, 0.03), (0.015, 0.015, 0.015), 0.008)
    model = Model(
        bodies=(Body("b", mesh, (MaterialAssignment(SNH, 1000.0),)),),
        fixed=(Fixed("b", mesh.node_sets["z_min"]),),
        cavities=(Cavity("c", "b", "cavity"),),
        rayleigh_mass=5.0,
    )
    return System(model)


def run(system, newton: NewtonOptions, steps: int = 8, dt: float = 0.01, peak: float = 2.0e4):
    """Implicit Euler under a pressure ramp to `peak` Pa over `steps` steps; (final positions,
    list of StepReports)."""
    integ = ImplicitEuler(newton=newton)
    state = system.rest_state()
    reports = []
    for k in range(steps):
        state, rep = integ.step(system, state, Control(np.array([peak * (k + 1) / steps])), dt)
        rep.raise_for_status()
        reports.append(rep)
    return state.positions, reports


# ------------------------------------------------------------------------------ PCG
def spd_pair(n: int = 60, perturbation: float = 0.2, seed: int = 3):
    """A sparse SPD matrix A (a shifted 1-D Laplacian plus random SPD noise) and a nearby SPD
    matrix B, as a current tangent and the one of an earlier iterate."""
    rng = np.random.default_rng(seed)
    L = sp.diags([-np.ones(n - 1), 2.5 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]).toarray()
    R = rng.standard_normal((n, n)) / np.sqrt(n)
    A = L + 0.1 * R @ R.T
    S = rng.standard_normal((n, n)) / np.sqrt(n)
    B = A + perturbation * (S @ S.T)
    return sp.csr_matrix(A), B


def test_pcg_with_a_nearby_factor_reaches_the_direct_solution():
    A, B = spd_pair()
    b = np.random.default_rng(0).standard_normal(A.shape[0])
    x_ref = np.linalg.solve(A.toarray(), b)
    Binv = np.linalg.inv(B)
    out = preconditioned_cg(A.dot, lambda r: Binv @ r, b, 1e-12 * np.linalg.norm(b), 50)
    assert out.converged and not out.indefinite
    assert np.linalg.norm(out.x - x_ref) <= 1e-10 * np.linalg.norm(x_ref)
    assert np.linalg.norm(b - A @ out.x) <= 1.01e-12 * np.linalg.norm(b)  # the reported test
    # Unpreconditioned CG needs many more iterations than with the nearby factor.
    plain = preconditioned_cg(A.dot, lambda r: r.copy(), b, 1e-12 * np.linalg.norm(b), 500)
    assert plain.converged and plain.iterations > 2 * out.iterations


def test_pcg_with_the_exact_factor_takes_one_iteration():
    A, _ = spd_pair()
    b = np.ones(A.shape[0])
    Ainv = np.linalg.inv(A.toarray())
    out = preconditioned_cg(A.dot, lambda r: Ainv @ r, b, 1e-10 * np.linalg.norm(b), 5)
    assert out.converged and out.iterations == 1


def test_pcg_reports_non_positive_curvature_and_maxiter():
    A, B = spd_pair()
    A_indef = sp.csr_matrix(A.toarray() - 3.0 * np.eye(A.shape[0]))  # eigenvalues below 0
    b = np.random.default_rng(1).standard_normal(A.shape[0])
    out = preconditioned_cg(A_indef.dot, lambda r: r.copy(), b, 1e-12, 200)
    assert not out.converged and out.indefinite and out.x is None
    capped = preconditioned_cg(A.dot, lambda r: r.copy(), b, 1e-14, 2)
    assert not capped.converged and not capped.indefinite and capped.iterations == 2


# --------------------------------------------------------------- the Newton step by PCG
def test_krylov_newton_step_equals_the_direct_newton_step(block_system):
    """PCG on the current tangent H(u1), preconditioned by the PARDISO/SuperLU factor of the
    tangent at another state H(u0), gives the Newton step spsolve(H(u1), -g(u1))."""
    s = block_system
    ctl = Control(np.array([1.5e4]))
    u_rest = s.reduced(s.rest_positions)
    inertia = InertiaTerm(s.mass_reduced, s.mass_data, u_rest, 0.01)

    def evaluate(u):
        inputs = TermInputs(s.positions(u), u, s.checked_control(ctl), 1.0, 0.01)
        return s.evaluate(inputs, 2, "exact", [inertia])

    # u1: one full Newton step from rest (a deformed state); u0 = rest.
    ev0 = evaluate(u_rest)
    H0 = s.assembler.csr(ev0.H)
    u1 = u_rest - spla.spsolve(H0.tocsc(), ev0.gradient)
    ev1 = evaluate(u1)
    H1 = s.assembler.csr(ev1.H)
    assert spla.norm(H1 - H0) > 1e-3 * spla.norm(H0)  # the tangents do differ
    solver = s.linear_solver()
    solver.factor(ev0.H)  # the stale factor
    g = ev1.gradient
    d, slope, its = krylov_direction(H1, g, solver, 1e-12 * np.linalg.norm(g), 50)
    d_ref = spla.spsolve(H1.tocsc(), -g)
    assert d is not None and slope < 0 and its >= 2
    assert np.linalg.norm(d - d_ref) <= 1e-9 * np.linalg.norm(d_ref)
    # With too few iterations allowed it declines (the caller then factors H1).
    d_short, _, its_short = krylov_direction(H1, g, solver, 1e-14 * np.linalg.norm(g), 1)
    assert d_short is None and its_short == 1


# ------------------------------------------------------------------ implicit Euler runs
def test_policies_agree_on_the_converged_states_and_save_factorisations(block_system):
    x_ref, rep_ref = run(block_system, DIRECT)
    u_ref = x_ref - block_system.rest_positions
    scale = np.abs(u_ref).max()
    assert scale > 1e-4  # m: it inflated
    n_ref = sum(r.factorizations for r in rep_ref)
    assert n_ref == sum(r.iterations for r in rep_ref)  # the reference factors every iteration
    policies = {
        "chord": NewtonOptions(krylov=False),
        "default": DEFAULT,
        "krylov only": NewtonOptions(reuse_factor=False, krylov=True),
        "across steps": NewtonOptions(reuse_across_solves=True),
    }
    counts = {}
    for name, opt in policies.items():
        x, reps = run(block_system, opt)
        diff = np.abs(x - x_ref).max() / scale
        counts[name] = sum(r.factorizations for r in reps)
        print(
            f"{name}: max |x - x_direct| / max |u| = {diff:.1e}; factorisations {counts[name]} "
            f"(direct {n_ref}); Newton iterations {sum(r.iterations for r in reps)}, chord "
            f"{sum(r.reused for r in reps)}, PCG steps {sum(r.krylov_steps for r in reps)}"
        )
        assert diff <= 1e-6, name
        assert all(r.residual <= r.tolerance for r in reps), name  # the same convergence test
    steps = len(rep_ref)
    assert counts["default"] <= steps < n_ref  # at most one factorisation per step
    assert counts["chord"] <= steps
    assert counts["krylov only"] <= steps
    assert counts["across steps"] < steps  # some steps need no factorisation at all


def test_the_default_policy_is_deterministic(block_system):
    x1, r1 = run(block_system, DEFAULT, steps=4)
    x2, r2 = run(block_system, DEFAULT, steps=4)
    assert np.array_equal(x1, x2)
    assert [r.factorizations for r in r1] == [r.factorizations for r in r2]
    assert [r.reused for r in r1] == [r.reused for r in r2]


def test_a_step_does_not_depend_on_the_previous_steps_factor_by_default(block_system):
    """Without reuse_across_solves a step depends only on its inputs (a resumed run repeats an
    uninterrupted one bit for bit): the same step after a different history gives the same
    bits."""
    integ = ImplicitEuler(newton=DEFAULT)
    state = block_system.rest_state()
    state, _ = integ.step(block_system, state, Control(np.array([5e3])), 0.01)
    a, _ = integ.step(block_system, state, Control(np.array([1e4])), 0.01)
    other = ImplicitEuler(newton=DEFAULT)
    other.step(block_system, block_system.rest_state(), Control(np.array([2e4])), 0.005)  # another factor
    b, _ = other.step(block_system, state, Control(np.array([1e4])), 0.01)
    assert np.array_equal(a.positions, b.positions)


def test_full_newton_steps_keep_the_old_iteration_count(block_system):
    """With the policy off every iteration factors (the reference behaviour is kept)."""
    _, reps = run(block_system, DIRECT, steps=3)
    assert all(r.reused == 0 and r.krylov_steps == 0 for r in reps)
    _, reps = run(block_system, dataclasses.replace(DIRECT, reuse_across_solves=True), steps=3)
    assert all(r.factorizations == r.iterations for r in reps)


def test_follower_load_uses_chord_steps_but_no_pcg():
    """With a follower thrust the Newton matrix is unsymmetric (general LU): no PCG, chord steps
    and refactorisation only, and the same converged state as one factorisation per iteration."""
    from conftest import beam_mesh, clamped_beam_model
    from test_follower_load import tip_follower

    from softquad.integrators import Static

    length, side, young = 0.2, 0.01, 1.0e6
    mesh = beam_mesh(length, side, side, (10, 1, 1), 2)
    system = System(
        clamped_beam_model(mesh, StableNeoHookean.from_youngs(young, 0.0), 1000.0),
        extra_terms=[tip_follower(mesh)],
    )
    thrust = 1.0 * young * (side**4 / 12.0) / length**2  # alpha = P L^2 / (E I) = 1
    out = {}
    for name, opt in {"direct": DIRECT, "default": DEFAULT}.items():
        state, reps = system.rest_state(), []
        for k in range(1, 5):
            state, rep = Static(newton=opt).step(system, state, Control(rotor_thrusts=[thrust * k / 4]), 0.0)
            rep.raise_for_status()
            reps.append(rep)
        out[name] = (state.positions - mesh.points, reps)
    u_ref, reps_ref = out["direct"]
    u, reps = out["default"]
    assert np.abs(u_ref).max() > 0.05 * length  # a large deflection
    assert np.abs(u - u_ref).max() <= 1e-6 * np.abs(u_ref).max()
    assert all(r.krylov_steps == 0 for r in reps)
    assert sum(r.reused for r in reps) > 0
    assert sum(r.factorizations for r in reps) < sum(r.factorizations for r in reps_ref)
