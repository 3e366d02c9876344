"""The compiled per-step kernels of the ROM arms against the NumPy code they replace.

rom_coupling_kernel (moments, rigid rows, frame loads), rom_newton_kernel (tip loads, LU, the
whole chord Newton loop) and the vehicle's fused rigid-frame quantities, on random states of
the tiny test ROM (tests/test_quad_rom_arms.py's, from pytest's cache): they must agree to
round-off (1e-10 of each quantity's size; the formulas are the same, only the order of the
floating-point sums differs).
"""

from __future__ import annotations

import numpy as np
import pytest

from softquad.quad import rom_coupling_kernel as ck
from softquad.quad import rom_newton_kernel as kern
from softquad.quad.arms import HubMotion
from softquad.quad.params import load_vehicle
from softquad.quad.rom_arms import RomArms
from softquad.reduced.arm_rom import cached_arm_rom
from tests.test_quad_rom_arms import TEST_BUILD, TEST_TRAINING, hover_loads

TOL = 1e-10


@pytest.fixture(scope="module")
def params():
    return load_vehicle("pmsq")


@pytest.fixture(scope="module")
def arms(params, request):
    root = request.config.cache.mkdir("softquad_tiny_flight_rom")
    rom = cached_arm_rom(root, "tiny", 1, training=TEST_TRAINING, build=TEST_BUILD, show_progress=False)
    return RomArms(params, level="tiny", rom=rom)


def random_state(arms, seed):
    """A small random deformation and velocity of the four arms (about the hover's size)."""
    rng = np.random.default_rng(seed)
    arms.reset()
    L = arms._length_scale  # the size of a (mass-weighted): deformations of ~1e-3 of the arm
    arms.a = 1e-3 * L * rng.standard_normal((4, arms.r))
    arms.v = 1e-2 * L * rng.standard_normal((4, arms.r))
    return rng


def random_motion(rng):
    return HubMotion(rng.normal(0, 2, 3), rng.normal(0, 3, 3), rng.normal(0, 20, 3), rng.normal(0, 9.81, 3))


def close(got, want):
    got, want = np.asarray(got, float), np.asarray(want, float)
    assert got.shape == want.shape
    assert np.abs(got - want).max() <= TOL * max(np.abs(want).max(), 1e-30)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_arm_moments_equal_the_numpy_moments(arms, seed):
    rng = random_state(arms, seed)
    b = arms.a + 1e-3 * rng.standard_normal(arms.a.shape)
    for args in ((arms.a, arms.v), (arms.a, np.zeros_like(arms.v), b)):
        got, want = arms._arm_inertia(*args), arms._arm_inertia_reference(*args)
        assert got.mass == want.mass
        for f in ("first_moment", "second_moment", "linear_momentum", "angular_momentum", "velocity_moment"):
            close(getattr(got, f), getattr(want, f))


@pytest.mark.parametrize("seed", [0, 1])
def test_rigid_rows_of_all_arms_equal_the_per_arm_rows(arms, seed):
    random_state(arms, seed)
    got = arms._rigid_rows_all(arms.a)
    for k in range(4):
        close(got[k], arms._rigid_rows_hub(k, arms.a[k]))


@pytest.mark.parametrize("h", [None, 0.002, 0.01])
def test_frame_loads_equal_the_numpy_loads(arms, h):
    rng = random_state(arms, 3)
    motion = random_motion(rng)
    cs, Fs = arms._arm_loads(motion, h)
    cs_ref, Fs_ref = arms._arm_loads_reference(motion, h)
    for k in range(4):
        close(cs[k], cs_ref[k])
        close(Fs[k], Fs_ref[k])


def test_tip_loads_equal_the_operators_tip_loads(params, arms):
    rng = random_state(arms, 4)
    thrusts = rng.uniform(1.0, 4.0, 4)
    torques = params.arms.spin_directions * rng.uniform(0.01, 0.05, 4)
    _, tip = arms._kernel_arguments(np.zeros((4, 4)))
    close(kern.tip_loads(arms.a, thrusts, torques, *tip), arms.ops.tip_loads(arms.a, thrusts, torques))


def test_lu_solves_a_random_unsymmetric_system():
    rng = np.random.default_rng(5)
    A = rng.standard_normal((40, 40)) + 5 * np.eye(40)
    A[[0, 3]] = A[[3, 0]]  # a pivot that must be swapped
    A[0, 0] = 0.0
    b = rng.standard_normal(40)
    LU, piv = kern.lu_factor(A)
    x = kern.lu_solve(LU, piv, b)
    assert np.linalg.norm(A @ x - b) <= 1e-12 * np.linalg.norm(b)


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_step_equals_the_numpy_step(params, arms, seed):
    """One implicit step (and a static solve) of the compiled loop against _solve_reference:
    same iterate decisions, so the same solution to round-off and the same iteration count."""
    thrusts, torques = hover_loads(params)
    p = np.full((4, 4), 3e4)
    rng = random_state(arms, seed)
    motion = random_motion(rng)
    arms.couple_to_hub(None)
    for h in (0.002, None):
        start = (arms.a.copy(), arms.v.copy())
        results = []
        for solve in (arms._solve, arms._solve_reference):
            arms.a, arms.v = start[0].copy(), start[1].copy()
            arms._slow, arms.iterations, arms.refreshes = None, 0, 0
            results.append((solve(motion, thrusts, torques, p, h), arms.iterations, arms.refreshes))
        (a_k, it_k, ref_k), (a_r, it_r, ref_r) = results
        assert (it_k, ref_k) == (it_r, ref_r)
        assert it_k >= 1
        close(a_k, a_r)


def test_arm_moments_kernel_is_linear_in_the_velocity(arms):
    """N and h are linear in v, s and G do not depend on it (a check independent of the reference)."""
    rng = random_state(arms, 6)
    ops = arms.ops
    args = (arms.rotations, arms.offsets, ops.mass, ops.S0, ops.B, ops.flat_e, ops.C9, ops.G0)
    v1, v2 = rng.standard_normal((2, 4, arms.r))
    m1 = ck.arm_moments(arms.a, v1, arms.a, *args)
    m2 = ck.arm_moments(arms.a, v2, arms.a, *args)
    m12 = ck.arm_moments(arms.a, v1 + 2 * v2, arms.a, *args)
    for i in (2, 3, 4):
        close(m12[i], m1[i] + 2 * m2[i])
    for i in (0, 1):
        close(m12[i], m1[i])
