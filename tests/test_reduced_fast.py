"""The compiled reduced tangent and Newton loop (softquad.reduced.tangent_kernels, fast_step).

References: finite differences of the reduced gradient; the laws' NumPy element code with the
Galerkin products of SampledSet (the implementation the kernels replace,
ReducedModel.reference_tangent_parts); the Python Newton loop of softquad.reduced.newton with
that NumPy tangent (the plant before the compiled path), on the tiny arm's ROM.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_reduced_rom import tiny_rom_dir
from threadpoolctl import threadpool_limits

from softquad.arm.scene import build_arm_scene
from softquad.control.periodic import periodic_pressures
from softquad.errors import SceneError
from softquad.model.state import Control, FrameMotion
from softquad.plants.rom import DEFAULT_NEWTON, RomArmPlant
from softquad.reduced.fast_step import compiled_implicit_euler_step
from softquad.reduced.newton import ReducedExitStatus
from softquad.reduced.wall_polynomial import WallPolynomial

P = np.array([10e3, 30e3, 0.0, 20e3])


@pytest.fixture(autouse=True)
def _one_blas_thread():
    with threadpool_limits(1, user_api="blas"):
        yield


@pytest.fixture(scope="module")
def rom_dir(request):
    return tiny_rom_dir(request.config)


@pytest.fixture(scope="module")
def plant(rom_dir):
    return RomArmPlant(build_arm_scene(level="tiny"), rom_dir)


@pytest.fixture(scope="module")
def bent(plant):
    """A deformed state: the static equilibrium under two cavity pressures."""
    return plant.equilibrium_reduced([0.0, 40e3, 0.0, 20e3])[0]


def _rel(A, B):
    return np.abs(A - B).max() / np.abs(B).max()


def test_tangent_kernel_equals_the_numpy_laws_and_galerkin_products(plant, bent):
    m = plant.model
    assert {b.kind for b in m.blocks} == {"snh", "corotational"}
    for a in (np.zeros(m.r), bent):
        H_el, H_p = m.tangent_parts(a, P)
        R_el, R_p = m.reference_tangent_parts(a, P)
        assert _rel(H_el, R_el) < 1e-10
        assert _rel(H_p, R_p) < 1e-10
    assert m.tangent_parts(bent, np.zeros(4))[1] is None


def test_tangent_is_the_derivative_of_the_reduced_gradient(plant, bent):
    """Central differences of g (second order: the error falls 100x per 10x smaller step)."""
    m = plant.model
    H = m.tangent(bent, P)
    d = np.random.default_rng(1).normal(size=m.r)
    errs = []
    for h in (1e-3, 1e-4):
        s = h * np.linalg.norm(bent) / np.linalg.norm(d)
        fd = (m.potential(bent + s * d, 1, P)[1] - m.potential(bent - s * d, 1, P)[1]) / (2 * s)
        errs.append(np.linalg.norm(fd - H @ d) / np.linalg.norm(H @ d))
    assert errs[1] < 1e-6
    assert errs[1] < 0.05 * errs[0] or errs[1] < 1e-9


def test_scaled_stiffness_scales_the_tangent(plant, bent):
    m = plant.model
    try:
        m.set_stiffness_scales(snh=1.3, corotational=0.7)
        H_el, _ = m.tangent_parts(bent, P)
        R_el, _ = m.reference_tangent_parts(bent, P)
    finally:
        m.set_stiffness_scales()
    assert _rel(H_el, R_el) < 1e-10


def test_fixed_rotation_spine_tangent_is_exact_at_rest_only(plant, bent):
    m = plant.model
    exact0 = m.tangent_parts(np.zeros(m.r), P)[0]
    exact = m.tangent_parts(bent, P)[0]
    try:
        m.exact_spine_tangent = False
        fixed0 = m.tangent_parts(np.zeros(m.r), P)[0]
        fixed = m.tangent_parts(bent, P)[0]
    finally:
        m.exact_spine_tangent = True
    assert _rel(fixed0, exact0) < 1e-10
    assert _rel(fixed, exact) > 1e-8  # the rotation-variant part is missing once bent


def test_wall_polynomial_is_cubic_exact(plant, bent):
    """The pressure stiffness polynomial equals the triangle Hessians along a line, and its
    third-derivative tensor is symmetric."""
    m = plant.model
    wp = m._wall_poly
    assert isinstance(wp, WallPolynomial)
    c, r = wp.H0.shape[:2]
    T = wp.T.reshape(c, r, r, r)
    np.testing.assert_allclose(T, T.transpose(0, 2, 1, 3), rtol=0, atol=1e-12 * np.abs(T).max())
    np.testing.assert_allclose(T, T.transpose(0, 3, 2, 1), rtol=0, atol=1e-12 * np.abs(T).max())
    for t in (0.0, 0.5, 2.0):
        a = t * bent
        assert _rel(wp.stiffness(a, P), m.reference_tangent_parts(a, P)[1]) < 1e-10


def _run(plant, n_steps, dt=0.02, a_start=None):
    plant.reset_reduced(np.zeros((1, plant.r)) if a_start is None else a_start)
    states, reports = [], []
    for k in range(1, n_steps + 1):
        plant.step(Control(periodic_pressures(k * dt, 25e3, 35e3, 0.5)), dt)
        states.append(plant.a.copy())
        reports.append(plant.last_report.iterations)
    return np.array(states), reports


def test_compiled_step_follows_the_numpy_reference_plant(rom_dir):
    """The default plant (compiled Newton, fused tangent) against the plant before it (the
    Python Newton loop with the NumPy tangent): the same states to 1e-8 and the same Newton
    iteration counts, over a periodic input that needs fresh tangents and BFGS updates."""
    scene = build_arm_scene(level="tiny")
    new = RomArmPlant(scene, rom_dir)
    old = RomArmPlant(scene, rom_dir)
    old.compiled_newton = False
    old.model.tangent_parts = old.model.reference_tangent_parts  # type: ignore[method-assign]
    a0 = new.equilibrium_reduced(load_steps=2)
    s_new, it_new = _run(new, 40, a_start=a0)
    s_old, it_old = _run(old, 40, a_start=a0)
    assert _rel(s_new, s_old) < 1e-8
    assert it_new == it_old
    assert sum(it_new) > 40  # Newton did work (not a trivially settled input)


def test_compiled_and_python_newton_share_the_tangent_cache(rom_dir):
    """Python steps after compiled ones (and back) reuse the cached chord matrix: a run that
    switches mid-way equals the all-compiled run."""
    scene = build_arm_scene(level="tiny")
    a = RomArmPlant(scene, rom_dir)
    b = RomArmPlant(scene, rom_dir)
    s_a, _ = _run(a, 20)
    b.reset_reduced(np.zeros((1, b.r)))
    out = []
    for k in range(1, 21):
        b.compiled_newton = k % 2 == 0
        b.step(Control(periodic_pressures(k * 0.02, 25e3, 35e3, 0.5)), 0.02)
        out.append(b.a.copy())
    assert _rel(np.array(out), s_a) < 1e-8


@pytest.mark.parametrize("max_iterations", [1, 2])
def test_compiled_failures_are_reported_as_the_python_loop_reports_them(rom_dir, max_iterations):
    """A solve stopped by max_iterations: same status, iterate, history and message."""
    scene = build_arm_scene(level="tiny")
    opts = dataclasses.replace(DEFAULT_NEWTON, rtol=1e-13, max_iterations=max_iterations)
    reports = []
    for compiled in (True, False):
        plant = RomArmPlant(scene, rom_dir, newton=opts)
        plant.compiled_newton = compiled
        a1, _, rep = plant._solve(0, np.array([30e3, 0.0, 10e3, 0.0]), plant.model.gravity, 0.02)
        reports.append((a1, rep))
    (a_c, c), (a_p, p) = reports
    assert c.status is p.status is ReducedExitStatus.MAX_ITERATIONS
    assert c.message == p.message and "did not converge in" in c.message
    assert (c.iterations, c.tangent_evaluations, c.line_search_evals) == (
        p.iterations,
        p.tangent_evaluations,
        p.line_search_evals,
    )
    np.testing.assert_allclose(c.history, p.history, rtol=1e-8)
    assert _rel(a_c, a_p) < 1e-8


def test_compiled_step_rejects_a_bad_time_step(plant):
    with pytest.raises(SceneError, match="time step"):
        compiled_implicit_euler_step(
            plant.model, np.zeros(plant.r), np.zeros(plant.r), 0.0, P, np.zeros(plant.r)
        )


def test_output_volumes_equal_the_triangle_sums(plant, bent):
    """The outputs' cavity volumes (cubic polynomials of a) equal the volumes of all
    reconstructed wall triangles, and the rotations those of the fused observe kernel."""
    m = plant.model
    for a in (np.zeros(m.r), bent, 2.5 * bent):
        _, rot, vols = m.outputs(a)
        np.testing.assert_allclose(vols, m.cavity_volumes(a), rtol=1e-12)
        np.testing.assert_allclose(rot, m.tip_rotations(a), rtol=0, atol=1e-12)


def test_pressure_load_is_minus_the_walls_gradient(plant, bent):
    """pressure_load (the volume polynomials' derivative) equals minus the gradient of the
    sampled walls' potential, as the wall-force kernel computes it from the triangles."""
    from softquad.reduced import kernels

    m = plant.model
    surf, xi, cav, rest, _ = m._walls
    for a in (np.zeros(m.r), bent):
        x = m.sampled_positions(a)
        f = np.zeros_like(x)
        kernels.wall_forces(x, surf.triangles, surf.N, surf.dxi, surf.deta, surf.w, -P[cav] * xi, rest, f, 1)
        ref = -(m.rows_loc.T @ f.ravel())
        np.testing.assert_allclose(m.pressure_load(a, P), ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    assert not np.any(m.pressure_load(bent, np.zeros(4)))


def test_four_arms_in_one_compiled_call_equal_four_single_arm_steps(rom_dir):
    """The batched step of four undamped arms (fast_arms) against the arm-by-arm compiled
    steps, under a hub acceleration that loads each arm differently: the same states and
    iteration counts."""
    scene = build_arm_scene(level="tiny", n_arms=4)
    batched, single = RomArmPlant(scene, rom_dir), RomArmPlant(scene, rom_dir)
    assert batched.model.rayleigh == (0.0, 0.0)
    single._solve_arms = lambda p_all, hub, dt: (  # type: ignore[method-assign]
        single._solve(k, p_all[k], single.model.gravity - single._rotations[k].T @ hub, dt) for k in range(4)
    )
    hub = FrameMotion(linear_acceleration=np.array([2.0, -1.0, 3.0]))
    for plant in (batched, single):
        for k in range(1, 16):
            p = np.concatenate([periodic_pressures(k * 0.02 + j * 0.3, 25e3, 35e3, 0.5) for j in range(4)])
            plant.step(Control(p, frame=hub), 0.02)
    assert _rel(batched.a, single.a) < 1e-12
    assert batched.last_report.iterations == single.last_report.iterations
