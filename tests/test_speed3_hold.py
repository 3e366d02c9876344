"""Holding the Newton factorisation across implicit Euler steps (integrators.implicit_euler,
NewtonOptions.reuse_across_solves), secant-corrected chord steps (solvers.quasi_newton) and the
first-iterate predictors.

What is asserted: the converged states equal those of one factorisation per Newton iteration
(the reference policy) to 1e-6 of the displacement, with the convergence test unchanged; the
held factorisation is replaced exactly when the stated rule says so (a chord step that
contracts |g| by less than NewtonOptions.contraction, counted from the residual histories);
a fresh factorisation whenever the step does not continue the integrator's own last step
(restored state, dt change, another system, a solver someone else refactored), and then the
same bits as a fresh integrator. Factorisations are counted, never timed.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import softquad.integrators.base as integrators_base
from softquad.integrators import ImplicitEuler, Static
from softquad.materials import StableNeoHookean
from softquad.mesh import to_tet10
from softquad.mesh.generate import block_with_cavity
from softquad.model.model import Body, Cavity, Fixed, MaterialAssignment, Model
from softquad.model.state import Control, State
from softquad.solvers.newton import HOLD_ACROSS_STEPS, NewtonOptions
from softquad.solvers.quasi_newton import SecantMemory
from softquad.system import System

SNH = StableNeoHookean.from_youngs(1e5, 0.3)
DIRECT = NewtonOptions(reuse_factor=False, krylov=False)
#: The factor held across steps, chord steps corrected by 8 secant pairs, refactor on a poor
#: chord step (bench_step.py's "across-secant-chord").
HOLD = NewtonOptions(reuse_across_solves=True, secant_pairs=8, krylov=False)


def block_model(order: int = 1) -> Model:
    """test_factor_policy's 30 mm soft cube with a 15 mm cavity, clamped at z = 0."""
    mesh = block_with_cavity((0.03, 0.03, 0.03), (0.015, 0.015, 0.015), 0.008)
    mesh = to_tet10(mesh) if order == 2 else mesh
    return Model(
        bodies=(Body("b", mesh, (MaterialAssignment(SNH, 1000.0),)),),
        fixed=(Fixed("b", mesh.node_sets["z_min"]),),
        cavities=(Cavity("c", "b", "cavity"),),
        rayleigh_mass=5.0,
    )


@pytest.fixture(scope="module")
def block():
    return System(block_model())


@pytest.fixture(scope="module")
def block10():
    return System(block_model(order=2))


def pressure(k: int, steps: int, peak: float = 2.0e4) -> Control:
    return Control(np.array([peak * (k + 1) / steps]))


def run(system, newton: NewtonOptions, steps: int = 8, predictor: str = "velocity", integ=None):
    """Implicit Euler, dt = 10 ms, under a pressure ramp to 20 kPa: (final state, reports)."""
    integ = integ or ImplicitEuler(newton=newton, predictor=predictor)
    state, reports = system.rest_state(), []
    for k in range(steps):
        state, rep = integ.step(system, state, pressure(k, steps), 0.01)
        rep.raise_for_status()
        reports.append(rep)
    return state, reports


def relative_difference(state: State, reference: State, system) -> float:
    scale = np.abs(reference.positions - system.rest_positions).max()
    assert scale > 1e-4  # m: the cube inflated
    return float(np.abs(state.positions - reference.positions).max() / scale)


# ---------------------------------------------------------------------- secant memory
def test_secant_memory_satisfies_the_secant_equation_and_stays_positive_definite():
    rng = np.random.default_rng(4)
    n = 30
    Q = rng.standard_normal((n, n))
    A = Q @ Q.T + n * np.eye(n)  # the "true" Hessian
    P = A + 5.0 * np.diag(rng.random(n))  # an older one: the held factorisation
    Pinv = np.linalg.inv(P)
    mem = SecantMemory(5)
    for _ in range(7):
        s = rng.standard_normal(n)
        assert mem.push(s, A @ s)
    assert len(mem) == 5  # the oldest pairs were dropped
    s_last, y_last = s, A @ s
    # BFGS: the updated inverse maps the newest y onto its s exactly (Nocedal & Wright eq. 6.17)
    assert np.allclose(mem.apply(y_last, lambda r: Pinv @ r), s_last, rtol=1e-10, atol=1e-12)
    for _ in range(5):
        g = rng.standard_normal(n)
        assert g @ mem.apply(g, lambda r: Pinv @ r) > 0  # a descent direction -H^-1 g
    # A pair of negative curvature is not stored; an empty memory is the plain chord solve.
    assert not mem.push(s_last, -y_last) and mem.skipped == 1
    empty = SecantMemory(0)
    assert not empty.push(s_last, y_last)
    g = rng.standard_normal(n)
    assert np.array_equal(empty.apply(g, lambda r: Pinv @ r), Pinv @ g)


def test_secant_pairs_of_a_quadratic_make_the_chord_step_exact():
    """On a quadratic, BFGS with A-conjugate steps s_i (those of exact line searches) keeps
    every secant equation H y_i = s_i (the hereditary property), so after n pairs the
    corrected chord solve is A^-1 whatever the initial matrix (Nocedal & Wright sec. 6.1)."""
    rng = np.random.default_rng(5)
    n = 8
    Q = rng.standard_normal((n, n))
    A = Q @ Q.T + np.eye(n)
    _, V = np.linalg.eigh(A)  # eigenvectors are A-conjugate
    mem = SecantMemory(n)
    for i in range(n):
        s = V[:, i] * (1.0 + rng.random())
        mem.push(s, A @ s)
    g = rng.standard_normal(n)
    assert np.allclose(mem.apply(g, lambda r: r / 3.0), np.linalg.solve(A, g), rtol=1e-8)


# ------------------------------------------------------------------- implicit Euler runs
@pytest.mark.parametrize(
    ("options", "predictor"),
    [
        (HOLD, "velocity"),
        (HOLD, "acceleration"),
        (HOLD, "previous"),
        (NewtonOptions(**HOLD_ACROSS_STEPS), "acceleration"),
    ],
)
def test_held_factor_gives_the_reference_states_with_fewer_factorisations(block, options, predictor):
    ref, rep_ref = run(block, DIRECT)
    state, reps = run(block, options, predictor=predictor)
    diff = relative_difference(state, ref, block)
    n, n_ref = sum(r.factorizations for r in reps), sum(r.factorizations for r in rep_ref)
    print(
        f"{predictor}: rel diff {diff:.1e}, factorisations {n} (reference {n_ref}), "
        f"Newton iterations {sum(r.iterations for r in reps)}"
    )
    assert diff <= 1e-6
    assert all(r.residual <= r.tolerance for r in reps)  # the same convergence test
    assert n < len(reps) < n_ref  # fewer than one factorisation per step


def test_tet10_block_held_factor_gives_the_reference_states(block10):
    ref, rep_ref = run(block10, DIRECT, steps=4)
    state, reps = run(block10, HOLD, steps=4, predictor="acceleration")
    assert relative_difference(state, ref, block10) <= 1e-6
    assert sum(r.factorizations for r in reps) < sum(r.factorizations for r in rep_ref)


@pytest.fixture
def histories(monkeypatch):
    """The NewtonResults of every solve (their residual histories and counters)."""
    results = []
    minimize = integrators_base.minimize

    def recording(*args, **kwargs):
        r = minimize(*args, **kwargs)
        results.append(r)
        return r

    monkeypatch.setattr(integrators_base, "minimize", recording)
    return results


@pytest.mark.parametrize("contraction", [0.25, 0.05])
def test_the_factor_is_refreshed_exactly_when_a_chord_step_contracts_poorly(block, histories, contraction):
    """HOLD with krylov off: a step refactors iff one of its chord steps divides |g| by less
    than 1/contraction before it converged (the step that converges may contract less: no
    refactor follows it). The first step has no factor to start from."""
    _, reps = run(block, dataclasses.replace(HOLD, contraction=contraction))
    assert histories[0].factorizations >= 1
    for r in histories[1:]:
        h = np.array(r.history)
        before_last = (h[1:] / h[:-1])[:-1]
        if r.factorizations == 0:
            assert np.all(before_last <= contraction), h
            assert r.reused == r.iterations
        else:
            assert np.any(before_last > contraction), h
    counts = [r.factorizations for r in histories]
    print(f"contraction {contraction}: factorisations per step {counts}")
    if contraction == 0.05:  # the stricter rule refactors more often than the default's
        assert sum(counts) > sum(r.factorizations for r in run(block, HOLD)[1])


def test_a_step_that_does_not_continue_the_last_one_factors_afresh(block):
    integ = ImplicitEuler(newton=HOLD)
    s1, _ = integ.step(block, block.rest_state(), pressure(0, 4), 0.01)
    s2, r2 = integ.step(block, s1, pressure(1, 4), 0.01)
    assert r2.factorizations == 0  # it continued with the held factor
    # A dt that differs in its last bits, as a schedule's t(k+1) - t(k) do: held too.
    s2, r2b = integ.step(block, s2, pressure(1, 4), 0.010000000000000009)
    assert r2b.factorizations == 0
    # A restored copy of s2 (what plants' restore_state makes): fresh, and the same bits as a
    # fresh integrator from that state.
    copy = State(s2.positions.copy(), s2.velocities.copy(), s2.time)
    s3, r3 = integ.step(block, copy, pressure(2, 4), 0.01)
    fresh, rf = ImplicitEuler(newton=HOLD).step(block, copy, pressure(2, 4), 0.01)
    assert r3.factorizations >= 1 and np.array_equal(s3.positions, fresh.positions)
    assert r3.iterations == rf.iterations
    # A dt change: fresh.
    s4, r4 = integ.step(block, s3, pressure(3, 4), 0.005)
    assert r4.factorizations >= 1
    # Someone else factorises the same solver (a static solve): fresh.
    Static(newton=HOLD).step(block, s4, pressure(3, 4), 0.0)
    _, r5 = integ.step(block, s4, pressure(3, 4), 0.005)
    assert r5.factorizations >= 1
    # Another system with the same integrator: fresh.
    other = System(block_model())
    _, r6 = integ.step(other, other.rest_state(), pressure(0, 4), 0.01)
    assert r6.factorizations >= 1


def test_restore_gives_the_same_results_as_a_fresh_run(block):
    """A run interrupted after 3 steps and continued from the saved (copied) state by the same
    integrator repeats a fresh integrator's run from that state bit for bit, and the
    uninterrupted run to the tolerance."""
    integ = ImplicitEuler(newton=HOLD, predictor="acceleration")
    state = block.rest_state()
    for k in range(3):
        state, _ = integ.step(block, state, pressure(k, 6), 0.01)
    saved = State(state.positions.copy(), state.velocities.copy(), state.time)
    uninterrupted = state
    for k in range(3, 6):
        uninterrupted, _ = integ.step(block, uninterrupted, pressure(k, 6), 0.01)
    resumed, fresh = saved, saved
    other = ImplicitEuler(newton=HOLD, predictor="acceleration")
    for k in range(3, 6):
        resumed, _ = integ.step(block, resumed, pressure(k, 6), 0.01)
        fresh, _ = other.step(block, fresh, pressure(k, 6), 0.01)
    assert np.array_equal(resumed.positions, fresh.positions)
    assert relative_difference(resumed, uninterrupted, block) <= 1e-6


def test_bad_predictor_name_fails_early():
    with pytest.raises(ValueError, match="predictor"):
        ImplicitEuler(predictor="linear")


def test_coarse_arm_held_factor_gives_the_per_step_policy_states():
    """The PMSQ coarse arm (tet4, tied spine), bench_step.py's scenario for 5 steps: gravity
    plus 20 kPa in cavities 2 and 4, rising 1 kPa per 10 ms step. The held factor with the
    acceleration predictor against the per-step factor policy (main's default)."""
    from softquad.experiments.arm_plant import build_arm_plant
    from softquad.experiments.config import ExperimentConfig

    plant = build_arm_plant(ExperimentConfig(level="coarse"))
    p = np.array([0.0, 20e3, 0.0, 20e3])
    start = plant.equilibrium(p, load_steps=2)
    finals, counts = [], []
    policies = ((NewtonOptions(), "velocity"), (NewtonOptions(**HOLD_ACROSS_STEPS), "acceleration"))
    for options, predictor in policies:
        plant.integrator = ImplicitEuler(newton=options, predictor=predictor)
        plant.reset(start)
        n = 0
        for k in range(5):
            plant.step(Control(p + (k + 1) * np.array([0, 1e3, 0, 1e3])), 0.01)
            assert plant.last_report is not None
            n += plant.last_report.factorizations
        finals.append(plant.state.positions)
        counts.append(n)
    scale = np.abs(finals[0] - plant.system.rest_positions).max()
    assert scale > 5e-3  # m: the arm bent
    assert np.abs(finals[1] - finals[0]).max() <= 1e-6 * scale
    assert counts[1] < counts[0] == 5  # the old policy factors once per step
