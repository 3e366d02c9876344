"""Reduced-order arms on the flying vehicle (softquad.quad.rom_arms), tiny mesh, a small ROM.

The test ROM is trained like the default (a short set) plus the rotor tip-load runs
(TrainingConfig.tip_levels), 20 modes at most: built once into pytest's cache (~1 min).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from softquad.arm.scene import build_arm_scene
from softquad.errors import SceneError
from softquad.integrators import Static
from softquad.model.state import Control
from softquad.physics.follower import FollowerForceTerm
from softquad.quad.arms import ArmSet, HubMotion
from softquad.quad.coupling import locked_inertia
from softquad.quad.fem_arms import FemArms, tip_axis_pairs
from softquad.quad.follower_couple import FollowerCoupleTerm
from softquad.quad.params import load_vehicle
from softquad.quad.rom_arms import RomArms
from softquad.quad.vehicle import Quadrotor
from softquad.reduced.arm_rom import cached_arm_rom
from softquad.reduced.build import BuildConfig
from softquad.reduced.training import TrainingConfig
from softquad.system import System

TEST_TRAINING = TrainingConfig(
    static_levels=2,
    static_patterns=((2, 4), (1, 3), (1, 2, 3, 4)),
    n_sequences=1,
    sequence_s=1.0,
    n_hub_sequences=1,
    workers=1,
    tip_levels=3,
    tip_thrust_max_n=4.0,
)
TEST_BUILD = BuildConfig(max_modes=20, ecsw_tolerance=1e-3, wall_tolerance=1e-3, ecsw_snapshots=100_000)
#: Measured (this file's static check, 2026-12-16): the test ROM's hover tip deflection is
#: within STATIC_ERROR_MEASURED of the FEM's, as a fraction of the deflection; the test allows
#: 1.5x that, so that a change of the ROM's accuracy is seen, not round-off.
STATIC_ERROR_MEASURED = 0.0015


@pytest.fixture(scope="module")
def rom_dir(request):
    root = request.config.cache.mkdir("softquad_tiny_flight_rom")
    return cached_arm_rom(root, "tiny", 1, training=TEST_TRAINING, build=TEST_BUILD, show_progress=False)


@pytest.fixture(scope="module")
def params():
    return load_vehicle("pmsq")


@pytest.fixture(scope="module")
def arms(params, rom_dir):
    return RomArms(params, level="tiny", rom=rom_dir)


def hover_loads(params):
    T = params.paper_total_mass_kg * params.gravity_m_s2 / 4
    return np.full(4, T), params.arms.spin_directions * params.rotor.torque_to_thrust_m * T


def fem_static_tip(params, thrust, torque):
    """Tip displacement (arm frame) of one FEM arm under gravity and these rotor loads."""
    geometry = dataclasses.replace(params.arms.geometry, tip_mass_kg=params.rotor.mass_kg)
    g = np.array([0.0, 0.0, -params.gravity_m_s2])
    scene = build_arm_scene(geometry, "tiny", params.arms.materials, n_arms=1, gravity=g)
    model = scene.model
    probe = model.probes[0]
    sizes = [b.mesh.n_nodes for b in model.bodies]
    off = dict(zip([b.name for b in model.bodies], np.cumsum([0, *sizes[:-1]]), strict=True))
    local = np.asarray(probe.frame_nodes)
    pairs = tip_axis_pairs(model.body(probe.body).mesh.points, local) + off[probe.body]
    nodes = local + off[probe.body]
    terms = [FollowerForceTerm("t", 0, nodes, pairs), FollowerCoupleTerm("q", 1, nodes, pairs)]
    system = System(model, extra_terms=terms)
    state = system.rest_state()
    for s in np.linspace(0.25, 1.0, 4):
        state, report = Static().step(
            system, state, Control(np.zeros(4), s * np.array([thrust, torque])), 0.0
        )
        report.raise_for_status()
    p = system.probes
    x = state.positions
    return sum(w * (x[n] - system.rest_positions[n]) for n, w in zip(p.nodes[0], p.weights[0], strict=True))


def test_rom_arms_implement_the_protocol(params, arms):
    assert isinstance(arms, ArmSet)
    rigid_total = Quadrotor(params).total_mass
    assert Quadrotor(params, arms).total_mass == pytest.approx(rigid_total, rel=1e-9)


def test_settle_matches_the_static_fem_solve_under_hover_loads(params, arms):
    thrusts, torques = hover_loads(params)
    arms.reset()
    arms.settle(
        HubMotion(gravity=np.array([0.0, 0.0, -params.gravity_m_s2])), thrusts, torques, np.zeros((4, 4))
    )
    got = arms.tip_displacements()
    for k in (0, 1):  # the two spin directions
        expected = fem_static_tip(params, thrusts[k], torques[k])
        err = np.linalg.norm(got[k] - expected) / np.linalg.norm(expected)
        print(f"arm {k + 1}: ROM {1e3 * got[k]} mm, FEM {1e3 * expected} mm, error {100 * err:.2f} %")
        assert expected[2] > 1e-3  # the thrust lifts the tip by millimetres
        assert err < 1.5 * STATIC_ERROR_MEASURED


def hover_state(params, arms):
    thrusts, torques = hover_loads(params)
    arms.reset()
    arms.settle(
        HubMotion(gravity=np.array([0.0, 0.0, -params.gravity_m_s2])), thrusts, torques, np.zeros((4, 4))
    )
    return thrusts, torques


def test_projected_rotor_load_jacobian_matches_finite_differences(params, arms):
    thrusts, torques = hover_state(params, arms)
    a = arms.a[1].copy()  # deformed (the tip is lifted and twisted)
    ops = arms.ops
    f, J = ops.tip_load(a, thrusts[1], torques[1], jacobian=True)
    assert J is not None
    pts, axes = ops.rotor_points_axes(arms.a)
    for k in range(4):
        p1, n1 = ops.rotor_point_axis(arms.a[k])
        np.testing.assert_allclose(pts[k], p1, rtol=0, atol=1e-15)
        np.testing.assert_allclose(axes[k], n1, rtol=0, atol=1e-15)
    batched = ops.tip_loads(arms.a, thrusts, torques)  # all arms at once: the same loads
    singles = np.array([ops.tip_load(arms.a[k], thrusts[k], torques[k])[0] for k in range(4)])
    np.testing.assert_allclose(batched, singles, rtol=1e-12, atol=1e-12 * np.abs(singles).max())

    def central(h):
        fd = np.empty_like(J)
        for i in range(len(a)):
            e = np.zeros_like(a)
            e[i] = h
            plus = ops.tip_load(a + e, thrusts[1], torques[1])[0]
            fd[:, i] = (plus - ops.tip_load(a - e, thrusts[1], torques[1])[0]) / (2 * h)
        return fd

    h = 1e-3 * float(np.abs(a).max())  # a is in mass-weighted units (|a| ~ 3e-4 here)
    err_h, err_h2 = np.abs(J - central(h)).max(), np.abs(J - central(h / 2)).max()
    print(f"|J| = {np.abs(J).max():.3e}; FD error {err_h:.2e} (h), {err_h2:.2e} (h/2)")
    assert np.abs(J - J.T).max() > 1e-3 * np.abs(J).max()  # follower loads: not symmetric
    assert err_h2 < 1e-6 * np.abs(J).max()
    assert err_h2 < err_h / 3.0  # second-order convergence of the central difference to J


def test_reduced_frame_loads_and_moments_are_those_of_the_reconstructed_field(params, arms):
    hover_state(params, arms)
    ops, model, system = arms.ops, arms.model, arms.system
    a = arms.a[0]
    v = np.random.default_rng(0).normal(size=arms.r)
    A = np.random.default_rng(1).normal(size=(3, 3))
    x = model.positions(a)
    u = model.velocities(v)
    M = system.mass_full
    expected = model.V.T @ (M @ (x @ A.T).ravel())
    np.testing.assert_allclose(
        ops.field_load(A, a), expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max()
    )
    Mx = (M @ x.ravel()).reshape(-1, 3)
    Mu = (M @ u.ravel()).reshape(-1, 3)
    np.testing.assert_allclose(ops.cross_moment(a, a), x.T @ Mx, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ops.velocity_moment(a, v), x.T @ Mu, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ops.first_moment(a), Mx.sum(axis=0) / 1.0, rtol=1e-12)
    np.testing.assert_allclose(ops.reduced_mass, model.V.T @ (M @ model.V), rtol=1e-12, atol=1e-15)


@pytest.fixture(scope="module")
def fem_system(params):
    return FemArms(params, level="tiny").system


def test_root_wrench_and_inertia_equal_the_full_model_on_the_reconstructed_field(params, rom_dir, fem_system):
    arms = RomArms(params, level="tiny", rom=rom_dir)
    quad = Quadrotor(params, arms)  # couples the hub (the implicit hub DOFs, as FemArms)
    np.testing.assert_allclose(
        arms.full_state().positions * 0 + arms.mesh()[1], fem_system.rest_positions, atol=1e-12
    )
    thrusts, torques = hover_loads(params)
    motion = HubMotion(
        np.array([0.4, -0.3, 1.1]),
        np.array([0.5, -0.8, 2.0]),
        np.array([3.0, 1.5, -4.0]),
        np.array([0.0, -1.0, -9.7]),
    )
    p = np.zeros((4, 4))
    p[0, [1, 3]] = 6e4
    p[2, 0] = 4e4
    arms.settle(motion, thrusts, torques, p)
    dt = 2e-3
    for _ in range(2):  # a moving start (v0 != 0)
        arms.step(motion, 1.1 * thrusts, torques, 1.2 * p, dt)
    old = arms.full_state()
    inert_fem = fem_system.inertia(old)
    inert = arms.inertia()
    for name in (
        "mass",
        "first_moment",
        "second_moment",
        "linear_momentum",
        "angular_momentum",
        "velocity_moment",
    ):
        e, g = np.asarray(getattr(inert_fem, name)), np.asarray(getattr(inert, name))
        np.testing.assert_allclose(g, e, rtol=1e-10, atol=1e-10 * max(np.abs(e).max(), 1e-12))
    result = arms.step(motion, 1.2 * thrusts, 0.8 * torques, 1.3 * p, dt)
    new = arms.full_state()
    f = FemArms.control(None, motion, 1.2 * thrusts, 0.8 * torques, 1.3 * p)
    F, M = fem_system.root_wrench(new, old, f, dt)
    # The coupling's d'Alembert load, exactly as FemArms.step computes it.
    s = fem_system
    d = s.reduced(new.positions) - s.reduced(old.positions) - dt * s.reduced_velocity(old.velocities)
    U = s.hub_coupling(old.positions)
    A_rel = -np.linalg.solve(locked_inertia(quad.rigid, inert_fem), U.T @ d) / dt**2
    g = (s.mass_full @ (s.rigid_modes(old.positions) @ A_rel)).reshape(-1, 3)
    F, M = F - g.sum(axis=0), M - np.cross(new.positions, g).sum(axis=0)
    scale = np.abs(np.concatenate([F, M])).max()
    print("root wrench FEM", F, M, "ROM", result.root_force_n, result.root_torque_nm)
    np.testing.assert_allclose(result.root_force_n, F, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(result.root_torque_nm, M, rtol=0, atol=1e-9 * scale)
    assert np.linalg.norm(np.concatenate([new.velocities.ravel()])) > 0  # the arms did move


def free_params(params):
    """No gravity, rotors that can stop (zero thrust)."""
    return dataclasses.replace(
        params, gravity_m_s2=0.0, rotor=dataclasses.replace(params.rotor, speed_min_rad_s=0.0)
    )


def world_momentum(quad, mass_full):
    """Total P and L about the composite com, node by node from the reconstructed world
    positions and velocities with the full consistent mass (independent of softquad.quad.coupling)."""
    s, arms = quad.state, quad.arms
    R, c, ch = s.rotation, s.position, quad.rigid.com
    w = s.angular_velocity
    full = arms.full_state()
    x, v = full.positions, full.velocities
    r = c - R @ ch + x @ R.T
    VO = R.T @ s.velocity + np.cross(ch, w)
    u = (VO + np.cross(w, x) + v) @ R.T
    Mu = (mass_full @ u.ravel()).reshape(-1, 3)
    mu = np.asarray(mass_full.sum(axis=1)).ravel()[::3]
    com = (quad.rigid.mass * c + mu @ r) / (quad.rigid.mass + mu.sum())
    P = quad.rigid.mass * s.velocity + Mu.sum(0)
    L = np.cross(c - com, quad.rigid.mass * s.velocity) + R @ quad.rigid.inertia @ w
    L += np.cross(r - com, Mu).sum(0)
    return P, L


@pytest.mark.parametrize("arm_every", [1, 4])
def test_free_floating_vehicle_with_actuated_rom_arms_conserves_momentum(params, rom_dir, arm_every):
    import scipy.sparse as sp

    from softquad.quad.dynamics import HubState
    from softquad.quad.rotation import quat_from_rotvec

    p = free_params(params)
    arms = RomArms(p, level="tiny", rom=rom_dir, arm_every=arm_every)
    quad = Quadrotor(p, arms)
    mass_full = sp.block_diag([arms.system.mass_full] * 4, format="csr")
    start = HubState(
        np.array([0.1, -0.2, 1.0]),
        quat_from_rotvec(np.array([0.2, -0.1, 0.4])),
        np.array([0.05, 0.02, -0.03]),
        np.array([0.3, -0.2, 0.8]),
        np.zeros(4),
    )
    quad.reset(start)
    P0, L0 = world_momentum(quad, mass_full)
    dP = dL = 0.0
    steps, dt = 40, 2e-3
    for k in range(steps):
        ramp = min((k + 1) / steps, 1.0)
        pr = np.zeros((4, 4))
        pr[0] = [0.0, 1.0e5 * ramp, 0.0, 1.0e5 * ramp]  # arm 1 bends sideways
        pr[1] = [8.0e4 * ramp, 0.0, 0.0, 0.0]  # arm 2 down and sideways
        quad.step(np.zeros(4), dt, pr)
        P, L = world_momentum(quad, mass_full)
        dP, dL = max(dP, np.linalg.norm(P - P0)), max(dL, np.linalg.norm(L - L0))
    dP, dL = dP / np.linalg.norm(P0), dL / np.linalg.norm(L0)
    print(f"ROM arms, arm_every {arm_every}: |dP|/|P| = {dP:.2e}, |dL|/|L| = {dL:.2e}")
    assert np.linalg.norm(arms.tip_displacements()[0]) > 1e-3  # the arms did morph (m)
    assert dP < 1e-6 and dL < 1e-6


def test_hover_flight_with_rom_arms_stays_at_hover(params, rom_dir, tmp_path):
    from softquad.quad.runner import run_scenario

    arms = RomArms(params, level="tiny", rom=rom_dir)
    summary = run_scenario("hover", tmp_path, arms=arms, duration=0.1, plots=False)
    print({k: summary[k] for k in ("max_position_error_m", "max_attitude_error_deg", "max_tip_deflection_m")})
    assert summary["arms"] == "RomArms" and summary["n_steps"] == 50
    assert summary["max_tip_deflection_m"] > 1e-3  # hovering on deflected arms
    assert summary["max_position_error_m"] < 1e-9
    assert summary["max_attitude_error_deg"] < 1e-6


def test_fly_cli_with_rom_arms(rom_dir, tmp_path):
    import json

    from softquad.cli_fly import main

    out = tmp_path / "run"
    argv = ["hover", "--out", str(out), "--arms", "rom", "--level", "tiny", "--rom", str(rom_dir)]
    assert (
        main([*argv, "--duration", "0.02", "--no-plots", "--pvd-rate", "100", "-q", "--arm-rate", "250"]) == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["arms"] == "RomArms" and summary["arm_every"] == 2 and summary["arm_rate_hz"] == 250
    assert (out / "vehicle.pvd").is_file()
    assert (
        main([*argv, "--duration", "0.02", "--no-plots", "-q", "--arm-rate", "300"]) == 2
    )  # 300 does not divide 500
    assert main(["hover", "--out", str(out), "--arm-rate", "100", "-q"]) == 2  # rigid arms: no arm rate


def test_tip_load_training_is_off_by_default_and_keeps_the_default_settings():
    from softquad.reduced.arm_rom import DEFAULT_TRAINING, FLIGHT_TRAINING
    from softquad.reduced.training import training_runs

    d = DEFAULT_TRAINING.to_json()
    assert not any(k.startswith("tip_") for k in d)  # the default ROM's cache key is unchanged
    other = dataclasses.replace(DEFAULT_TRAINING, tip_thrust_max_n=9.0, tip_pressure_patterns=((1,),))
    assert other.to_json() == d  # tip settings count only when tip runs are on
    base = training_runs(DEFAULT_TRAINING)
    runs = training_runs(FLIGHT_TRAINING)
    assert runs[: len(base)] == base  # the default runs keep their indices (and random streams)
    tips = runs[len(base) :]
    assert [(r.kind, r.pattern, r.sign) for r in tips] == [
        ("tip", (), 1),
        ("tip", (), -1),
        ("tip", (2, 4), 1),
        ("tip", (1, 3), 1),
    ]
    with pytest.raises(SceneError, match="tip_levels"):
        TrainingConfig(tip_levels=-1)
