"""The compiled per-step kernels of the ROM arms against the NumPy code they replace.

rom_coupling_kernel (moments, rigid rows, frame loads), rom_newton_kernel (tip loads, the whole
chord Newton loop) and the vehicle's fused rigid-frame quantities, on random states of
the tiny test ROM (tests/test_quad_rom_arms.py's, from pytest's cache): they must agree to
round-off (1e-10 of each quantity's size; the formulas are the same, only the order of the
floating-point sums differs).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_quad_rom_arms import TEST_BUILD, TEST_TRAINING, hover_loads

from softquad.quad import rom_arms_reference as ref
from softquad.quad import rom_coupling_kernel as ck
from softquad.quad import rom_newton_kernel as kern
from softquad.quad.arms import HubMotion
from softquad.quad.params import load_vehicle
from softquad.quad.rom_arms import RomArms
from softquad.reduced.arm_rom import cached_arm_rom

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
        got, want = arms._arm_inertia(*args), ref.arm_inertia_reference(arms, *args)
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


def test_rotor_poses_and_external_wrench_equal_the_numpy_ones(params, arms):
    rng = random_state(arms, 8)
    arms._poses = None
    for got, want in zip(arms._rotor_poses(), ref.rotor_poses_reference(arms), strict=True):
        close(got, want)
    motion = random_motion(rng)
    thrusts, torques = rng.uniform(1.0, 4.0, 4), rng.normal(0, 0.05, 4)
    inert = arms._arm_inertia(arms.a, arms.v)
    close(
        arms._external_wrench(motion, thrusts, torques, inert),
        ref.external_wrench_reference(arms, motion, thrusts, torques, inert),
    )


def test_tip_displacements_equal_the_models(arms):
    random_state(arms, 9)
    close(arms.tip_displacements(), np.array([arms.model.tip_displacements(a)[0] for a in arms.a]))


def test_coupling_matrix_equals_the_numpy_matrix(arms):
    """blockdiag(M_r)/h^2 - U K^-1 U^T / h^2 with U the stacked rigid rows, K the locked inertia."""
    from softquad.quad import vehicle_kernel as vk
    from softquad.quad.coupling import locked_inertia, spatial_inertia

    rng = random_state(arms, 10)
    hub = random_hub(rng)
    inert = arms._arm_inertia(arms.a, arms.v)
    K = vk.locked_inertia(spatial_inertia(hub), inert.mass, inert.first_moment, inert.second_moment)
    close(K, locked_inertia(hub, inert))
    rows, h = arms._rigid_rows_all(arms.a), 0.002
    U = np.vstack([rows[k].T for k in range(4)])
    want = np.kron(np.eye(4), arms.ops.reduced_mass / h**2) - U @ np.linalg.solve(K, U.T) / h**2
    close(ck.coupling_matrix(arms.ops.reduced_mass, h, rows, K), want)


@pytest.mark.parametrize("coupled", [True, False])
def test_held_wrench_equals_the_numpy_one(params, arms, coupled):
    from softquad.quad import rom_step_kernel as rsk

    rng = random_state(arms, 12)
    arms.couple_to_hub(random_hub(rng) if coupled else None)
    thrusts, torques = hover_loads(params)
    h = 0.002
    arms._prepare(random_motion(rng), thrusts, torques, np.zeros((4, 4)), h)  # sets the rows, K at a0
    a0, v0 = arms.a.copy(), arms.v.copy()
    a1 = a0 + h * v0 + 1e-4 * arms._length_scale * rng.standard_normal(a0.shape)
    rows0, K = arms._coupling if coupled else (np.zeros((4, 6, arms.r)), np.eye(6))
    ops = arms.ops
    got = rsk.held_wrench(
        a1, a0, a1 - a0 - h * v0, h, rows0, K, coupled, arms._arm_inertia(a0, v0).first_moment,
        arms.rotations, arms.offsets, ops.B, ops.L0, ops.Leps, ops.mass, ops.S0, ops.flat_e, ops.C9, ops.G0,
    )  # fmt: skip
    close(got, ref.held_wrench_reference(arms, a1, a0, v0, h))
    arms.couple_to_hub(None)


def test_kernel_arguments_equal_the_models(arms):
    p = np.random.default_rng(11).uniform(0, 9e4, (4, 4))
    pot, _ = arms._kernel_arguments(p)
    for k in range(4):
        want = arms.model.kernel_arguments(p[k])
        got = (*pot[:-2], pot[-2][k], pot[-1])
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            assert np.array_equal(g, w)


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


# ---------------------------------------------------------------------------- vehicle kernels
def random_hub(rng):
    from softquad.quad.mass import MassProperties

    L = rng.standard_normal((3, 3))
    return MassProperties(0.6, rng.normal(0, 0.01, 3), 1e-3 * (L @ L.T + np.eye(3)))


def random_arm_inertia(rng):
    from softquad.quad.arms import ArmInertia

    L = rng.standard_normal((3, 3))
    return ArmInertia(
        0.4, rng.normal(0, 0.02, 3), 1e-3 * (L @ L.T + np.eye(3)), rng.normal(0, 0.01, 3),
        rng.normal(0, 1e-3, 3), rng.normal(0, 1e-3, (3, 3)),
    )  # fmt: skip


def random_rotation(rng):
    from softquad.quad.rotation import quat_from_rotvec, quat_to_rotmat

    return quat_to_rotmat(quat_from_rotvec(rng.normal(0, 1, 3)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_vehicle_kernels_equal_the_coupling_functions(seed):
    from softquad.quad import coupling
    from softquad.quad import vehicle_kernel as vk

    rng = np.random.default_rng(seed)
    hub, arms = random_hub(rng), random_arm_inertia(rng)
    R, c, about = random_rotation(rng), rng.normal(0, 1, 3), rng.normal(0, 1, 3)
    pose = coupling.Pose(c, R)
    A, b = vk.momentum_map(
        R, c, hub.mass, hub.com, hub.inertia, arms.mass, arms.first_moment, arms.second_moment,
        arms.linear_momentum, arms.angular_momentum, about,
    )  # fmt: skip
    A_ref, b_ref = coupling.momentum_map(pose, hub, arms, about)
    close(A, A_ref)
    close(b, b_ref)
    close(
        vk.composite_com(R, c, hub.mass, hub.com, arms.mass, arms.first_moment),
        coupling.composite_com(pose, hub, arms),
    )
    pts, axes = rng.normal(0, 0.2, (4, 3)), rng.normal(0, 1, (4, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    thrusts, torques = rng.uniform(1, 4, 4), rng.normal(0, 0.05, 4)
    got = vk.rotor_wrench_world(R, c, hub.com, pts, axes, thrusts, torques, about)
    want = coupling.rotor_wrench_world(pose, hub.com, pts, axes, thrusts, torques, about)
    for g, w in zip(got, want, strict=True):
        close(g, w)
    w, g_hub = rng.normal(0, 3, 3), rng.normal(0, 9.81, 3)
    got = vk.rigid_frame_acceleration(
        coupling.spatial_inertia(hub), hub.mass, hub.com, hub.inertia_about(np.zeros(3)), arms.mass,
        arms.first_moment, arms.second_moment, arms.linear_momentum, arms.velocity_moment, w, pts, axes,
        thrusts, torques, g_hub,
    )  # fmt: skip
    close(got, coupling.rigid_frame_acceleration(hub, arms, w, pts, axes, thrusts, torques, g_hub))


@pytest.mark.parametrize("apply_rotor_loads", [True, False])
def test_rk4_kernel_equals_dynamics_rk4_step(apply_rotor_loads):
    from softquad.quad import vehicle_kernel as vk
    from softquad.quad.dynamics import RigidBodyModel, rk4_step

    rng = np.random.default_rng(7)
    hub = random_hub(rng)
    axes = np.tile([0.0, 0.0, 1.0], (4, 1)) + rng.normal(0, 0.1, (4, 3))
    model = RigidBodyModel(
        hub.mass, hub.inertia, np.array([0, 0, -9.81]), rng.normal(0, 0.2, (4, 3)), axes,
        np.array([1.0, -1, 1, -1]), 1e-6, 1e-8, 0.03, 50.0, 2500.0, apply_rotor_loads,
    )  # fmt: skip
    x = np.concatenate(
        [rng.normal(0, 1, 6), [1.0, 0.1, -0.2, 0.3], rng.normal(0, 2, 3), rng.uniform(800, 1500, 4)]
    )
    x[6:10] /= np.linalg.norm(x[6:10])
    cmd, f, t = rng.uniform(800, 1500, 4), rng.normal(0, 1, 3), rng.normal(0, 0.1, 3)
    want = x
    for _ in range(3):
        want = rk4_step(want, cmd, 0.002, model, f, t)
    got, ok = vk.rk4_step(
        x, cmd, 0.002, 3, model.mass, model.inertia, model.inertia_inv, model.gravity,
        model.wrench_per_thrust, model.thrust_coefficient, apply_rotor_loads, model.time_constant_s, f, t,
    )  # fmt: skip
    assert ok
    close(got, want)


def test_exchange_impulse_kernel_equals_the_coupling_version(params, arms):
    """The compiled end of a soft step against the former NumPy one (coupling.py), on a vehicle
    carrying the ROM arms in a random state."""
    from softquad.quad.soft_step import SoftStep

    class Vehicle:  # what SoftStep reads of a Quadrotor
        pass

    rng = random_state(arms, 13)
    v = Vehicle()
    v.rigid, v.arms, v.gravity = random_hub(rng), arms, np.array([0.0, 0.0, -9.81])
    v.total_mass = v.rigid.mass + arms.mass_kg()
    step = SoftStep(v)
    x = np.concatenate(
        [rng.normal(0, 1, 6), [1.0, 0.1, -0.2, 0.3], rng.normal(0, 2, 3), rng.uniform(800, 1500, 4)]
    )
    x[6:10] /= np.linalg.norm(x[6:10])
    thrusts, torques = rng.uniform(1, 4, 4), rng.normal(0, 0.05, 4)
    rho, P0, L0, F0, M0 = rng.normal(0, 1, (5, 3))
    args = (0.002, thrusts, torques, rho, P0, L0, F0, M0)
    got, want = step._exchange_impulse(x.copy(), *args), step._exchange_impulse_reference(x.copy(), *args)
    for part in (slice(0, 3), slice(3, 6), slice(10, 13)):  # position, velocity, angular velocity
        close(got[part], want[part])
    assert np.array_equal(got[6:10], x[6:10]) and np.array_equal(got[13:], x[13:])


class NumpyRomArms(RomArms):
    """RomArms on the NumPy reference of every compiled piece (the code before the kernels)."""

    def _solve(self, *args):
        return self._solve_reference(*args)

    def _arm_loads(self, motion, h):
        return self._arm_loads_reference(motion, h)

    def _arm_inertia(self, a, v, b=None):
        return ref.arm_inertia_reference(self, a, v, b)

    def _external_wrench(self, motion, thrusts, torques, inert):
        return ref.external_wrench_reference(self, motion, thrusts, torques, inert)

    def _rotor_poses(self):
        return ref.rotor_poses_reference(self)


@pytest.mark.parametrize("arm_every", [1, 5])
def test_morphing_flight_on_compiled_arms_equals_the_numpy_arms(params, request, arm_every):
    """hover-morphing, 30 control steps (with the pressures ramping), arms stepped every
    arm_every steps: the compiled arms and the NumPy ones give the same flight to round-off."""
    from softquad.quad.flight import fly
    from softquad.quad.scenario import load_scenario
    from softquad.quad.vehicle import Quadrotor

    root = request.config.cache.mkdir("softquad_tiny_flight_rom")
    rom = cached_arm_rom(root, "tiny", 1, training=TEST_TRAINING, build=TEST_BUILD, show_progress=False)
    scenario = load_scenario("hover-morphing")
    logs = []
    for cls in (RomArms, NumpyRomArms):
        p0 = scenario.pressure(0.0)
        vehicle = Quadrotor(params, cls(params, level="tiny", rom=rom, arm_every=arm_every), "momentum", p0)
        logs.append(fly(vehicle, scenario.trajectory, 0.06, "morphing", scenario.pressure))
    fast, slow = logs
    assert np.abs(slow.cavity_pressures_pa[-1] - slow.cavity_pressures_pa[0]).max() > 0  # morphing
    assert np.abs(slow.tip_displacements_m).max() > 1e-3  # deflected arms (m)
    for name in (
        "position_m",
        "quaternion",
        "tip_displacements_m",
        "rotor_positions_m",
        "rotor_speeds_rad_s",
    ):
        close(getattr(fast, name), getattr(slow, name))
    assert np.abs(fast.velocity_m_s - slow.velocity_m_s).max() < 1e-12  # m/s (hover: ~1e-5 m/s)
