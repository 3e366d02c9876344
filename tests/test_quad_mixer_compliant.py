"""The compliant mixer (softquad.quad.sensitivity_mixer, softquad.quad.compliance; issue 8).

It allocates with dW/dT = B(q) + D, the derivative of the wrench the rotors deliver once the
arms have settled. Checked here:

* D of the ROM arms (reduced static tangent, compliance eq. 3-5) against central differences
  of the settled wrench over the thrusts (tiny mesh, the test ROM of test_quad_rom_arms);
* the generic D (forward differences of the settled wrench, for FEM arms) against the same;
* LeaningArms, a rigid stand-in whose rotor axes lean with their drag torque: its D in closed
  form; the yaw moment the settled arms deliver for a commanded one (compliant: the command to
  second order; morphing: the analytic (1 + 2x) / (1 + x) times it, reversed for x = -0.7);
* the rigid-arm limit: with rigid arms, or leaning arms of zero compliance, the compliant
  mixer's thrusts are the morphing mixer's to round-off, and D shrinks in proportion to the
  compliance.
"""

from __future__ import annotations

import numpy as np
import pytest

from softquad.errors import SceneError
from softquad.quad.allocation import MorphingMixer, allocation_matrix, make_mixer, wrench_matrix
from softquad.quad.arms import ArmStepResult, RigidArms
from softquad.quad.compliance import (
    NoCompliance,
    RomArmCompliance,
    SettledDifferenceCompliance,
    make_compliance,
)
from softquad.quad.hover_trim import HoverTrimProblem
from softquad.quad.params import load_vehicle
from softquad.quad.sensitivity_mixer import CompliantMixer
from softquad.quad.vehicle import Quadrotor

X = -0.7  # the leaning arms' r c T: yaw moment s kappa T (1 + x) per rotor (test_quad_hover_trim)


@pytest.fixture(scope="module")
def params():
    return load_vehicle("pmsq")


class LeaningArms(RigidArms):
    """Rigid arms whose rotor axes lean tangentially by beta_i = beta_0 + c Q_i (rad), Q_i the
    signed drag torque (N m): test_quad_hover_trim's stand-in for the coarse arms' yaw mechanism."""

    carries_rotor_loads = True

    def __init__(self, params, c_rad_per_nm: float, chiral_rad: float = 5e-4):
        super().__init__(params.arms, params.rotor)
        self.c, self.chiral = c_rad_per_nm, chiral_rad
        yaws = np.arctan2(self._positions[:, 1], self._positions[:, 0])
        self.tangents = np.stack([-np.sin(yaws), np.cos(yaws), np.zeros(4)], axis=1)

    def settle(self, motion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa) -> ArmStepResult:
        beta = self.chiral + self.c * np.asarray(rotor_torques_nm, float)
        axes = np.array([0.0, 0.0, 1.0]) + np.tan(beta)[:, None] * self.tangents
        self._axes = axes / np.linalg.norm(axes, axis=1)[:, None]
        return ArmStepResult(np.zeros(3), np.zeros(3), self.tip_displacements())

    def save_state(self) -> dict:
        return {"axes": self._axes.copy()}

    def restore_state(self, saved: dict) -> None:
        self._axes = saved["axes"].copy()

    def analytic_correction(self, thrusts, spins, kappa, levers) -> np.ndarray:
        """D (6, 4) in closed form: n_i = u / |u|, u = e3 + tan(beta_i) t_i, beta_i = beta_0 +
        c s_i kappa T_i, so dn_i/dT_i = (I - n n^T) t_i sec^2(beta_i) c s_i kappa / |u|; the rotor
        points and the centre of mass do not move; levers (4, 3): rotor points from the com."""
        D = np.zeros((6, 4))
        for i in range(4):
            beta = self.chiral + self.c * spins[i] * kappa * thrusts[i]
            u = np.array([0.0, 0.0, 1.0]) + np.tan(beta) * self.tangents[i]
            n = u / np.linalg.norm(u)
            dn = (np.eye(3) - np.outer(n, n)) @ self.tangents[i] / np.cos(beta) ** 2
            dn *= self.c * spins[i] * kappa / np.linalg.norm(u)
            r = levers[i]
            D[:3, i] = thrusts[i] * dn
            D[3:, i] = thrusts[i] * (np.cross(r, dn) + spins[i] * kappa * dn)
        return D


def leaning_quad(params, x: float = X) -> Quadrotor:
    T = params.paper_total_mass_kg * params.gravity_m_s2 / 4
    lever = float(np.linalg.norm(RigidArms.from_params(params).rotor_positions()[0]))
    return Quadrotor(params, LeaningArms(params, x / (lever * T)))


def mixer_for(quad: Quadrotor, kind: str):
    p = quad.params.rotor
    return make_mixer(
        kind,
        quad.nominal_rotor_positions(),
        quad.nominal_rotor_axes(),
        quad.spin,
        p.torque_to_thrust_m,
        p.thrust_min_n,
        p.thrust_max_n,
        vehicle=quad,
    )


def settled_wrench(quad: Quadrotor, thrusts: np.ndarray) -> np.ndarray:
    """(6,) the wrench about the com once the arms have settled under `thrusts` (hub held)."""
    HoverTrimProblem(quad).residual(thrusts)
    k = quad.params.rotor.torque_to_thrust_m
    return wrench_matrix(quad.rotor_positions(), quad.rotor_axes(), quad.spin, k) @ thrusts


def central_correction(quad: Quadrotor, rel_step: float = 1e-3) -> np.ndarray:
    """D = dW/dT - B(q) by central differences of the settled wrench, at the current thrusts."""
    T = quad.rotor_thrusts()
    problem = HoverTrimProblem(quad)
    base = problem.save(T)
    k = quad.params.rotor.torque_to_thrust_m
    B = wrench_matrix(quad.rotor_positions(), quad.rotor_axes(), quad.spin, k)
    J = np.empty((6, 4))
    for i in range(4):
        h = rel_step * T[i]
        plus, minus = T.copy(), T.copy()
        plus[i] += h
        minus[i] -= h
        J[:, i] = (settled_wrench(quad, plus) - settled_wrench(quad, minus)) / (2 * h)
        problem.restore(base)
    return J - B


# ------------------------------------------------------------------ leaning arms (closed form)
def test_settled_differences_match_the_leaning_arms_closed_form(params):
    quad = leaning_quad(params)
    T = quad.rotor_thrusts()
    kappa = params.rotor.torque_to_thrust_m
    expected = quad.arms.analytic_correction(T, quad.spin, kappa, quad.rotor_positions())
    D = SettledDifferenceCompliance(step=1e-6).correction(quad, T)
    scale = np.abs(expected).max()
    assert scale > 1e-3  # the yaw row: -2 x / (1 + ...) of kappa, not a round-off quantity
    np.testing.assert_allclose(D, expected, atol=1e-5 * scale)
    # the arms are left as they were (the flight starts from there)
    np.testing.assert_allclose(quad.rotor_thrusts(), T, rtol=1e-15)


def test_compliant_mixer_delivers_the_yaw_moment_the_morphing_one_reverses(params):
    """Command M_z = delta at the trim; settle the arms under each mixer's thrusts. The morphing
    mixer's thrust change per unit yaw moment is column 4 of A^-1, and the settled arms turn it
    into (A + D)_yaw . A^-1 e4 of yaw moment, D in closed form: about (1 + 2x)/(1 + x) = -1.33
    for equal thrusts (its geometry sees the drag torque and the current lean, not the lean
    that follows a thrust change), -1.38 at the trim's pair split. Reversed. The compliant
    mixer's settled moment is delta (to the forward differences' error)."""
    quad = leaning_quad(params)
    weight = quad.total_mass * params.gravity_m_s2
    kappa = params.rotor.torque_to_thrust_m
    A = allocation_matrix(quad.rotor_positions(), quad.rotor_axes(), quad.spin, kappa)
    D = quad.arms.analytic_correction(quad.rotor_thrusts(), quad.spin, kappa, quad.rotor_positions())
    predicted = float((A[3] + D[5]) @ np.linalg.inv(A)[:, 3])
    assert predicted == pytest.approx((1 + 2 * X) / (1 + X), rel=0.05)
    delta = 2e-4  # N m
    moments = {}
    for kind in ("morphing", "compliant"):
        problem = HoverTrimProblem(quad)
        base = problem.save(quad.rotor_thrusts())
        pos, axes = quad.rotor_positions(), quad.rotor_axes()
        alloc = mixer_for(quad, kind)(weight, np.array([0.0, 0.0, delta]), pos, axes)
        moments[kind] = settled_wrench(quad, alloc.thrusts_n)[5] / delta
        problem.restore(base)
    assert moments["morphing"] == pytest.approx(predicted, rel=1e-4)
    assert moments["morphing"] < -1.0
    assert moments["compliant"] == pytest.approx(1.0, abs=1e-3)


# ------------------------------------------------------------------ the rigid-arm limit
def test_rigid_arms_compliant_is_morphing(params):
    quad = Quadrotor(params)
    assert isinstance(make_compliance(quad.arms), NoCompliance)
    compliant, morphing = mixer_for(quad, "compliant"), mixer_for(quad, "morphing")
    pos, axes = quad.rotor_positions(), quad.rotor_axes()
    for M in ([0.0, 0.0, 0.0], [0.05, -0.02, 0.01], [0.0, 0.0, 0.3]):  # the last saturates yaw
        a, b = compliant(9.0, np.array(M), pos, axes), morphing(9.0, np.array(M), pos, axes)
        np.testing.assert_allclose(a.thrusts_n, b.thrusts_n, rtol=0, atol=1e-13)
        assert a.yaw_scale == pytest.approx(b.yaw_scale, abs=1e-13) and a.saturated == b.saturated


def test_stiff_leaning_arms_converge_to_the_morphing_mixer(params):
    """Zero compliance: the same thrusts to round-off; D proportional to the compliance."""
    M = np.array([0.02, -0.01, 0.004])
    diffs, corrections = [], []
    for x in (0.0, -0.01, -0.001):
        quad = leaning_quad(params, x)
        weight = quad.total_mass * params.gravity_m_s2
        pos, axes = quad.rotor_positions(), quad.rotor_axes()
        comp = mixer_for(quad, "compliant")
        a = comp(weight, M, pos, axes)
        b = MorphingMixer(quad.spin, params.rotor.torque_to_thrust_m, 0.0, 100.0)(weight, M, pos, axes)
        diffs.append(np.abs(a.thrusts_n - b.thrusts_n).max())
        corrections.append(np.abs(comp.compliance.correction(quad, quad.rotor_thrusts())).max())
    assert diffs[0] < 1e-9 and corrections[0] < 1e-9  # x = 0: forward differences of a linear W
    assert corrections[1] / corrections[2] == pytest.approx(10.0, rel=0.01)
    assert diffs[1] / diffs[2] == pytest.approx(10.0, rel=0.03)


def test_offset_filter_is_backward_euler(params):
    """Eq. (7): the offset w0 = -D T0 follows a change of T0 by dt / (tau + dt) per call; tau = 0
    takes it in full. make_mixer's compliant mixer filters with COMPLIANT_OFFSET_TAU_S."""
    import dataclasses

    from softquad.quad.allocation import COMPLIANT_OFFSET_TAU_S

    quad = leaning_quad(params)
    assert mixer_for(quad, "compliant").offset_time_constant_s == COMPLIANT_OFFSET_TAU_S > 0
    weight = quad.total_mass * params.gravity_m_s2
    p, dt, tau = params.rotor, params.control.dt, 0.1
    offsets = {}
    for t in (0.0, tau):
        quad.reset()
        mixer = CompliantMixer(quad, quad.spin, p.torque_to_thrust_m, 0.0, 100.0, offset_time_constant_s=t)
        mixer(weight, np.zeros(3), quad.rotor_positions(), quad.rotor_axes())
        first = mixer.offset.copy()
        speeds = quad.state.rotor_speeds * np.array([1.05, 0.97, 1.02, 1.0])
        quad.state = dataclasses.replace(quad.state, rotor_speeds=speeds)
        mixer(weight, np.zeros(3), quad.rotor_positions(), quad.rotor_axes())
        offsets[t] = (first, mixer.offset.copy())
    (a0, a1), (b0, b1) = offsets[0.0], offsets[tau]
    noise = 1e-9 * np.abs(a0).max()  # each mixer differences the settled wrench itself
    np.testing.assert_allclose(b0, a0, atol=noise)  # the first call starts from the state
    assert np.abs(a1 - a0).max() > 1e-4  # the offset moved with T0
    np.testing.assert_allclose(b1, b0 + dt / (tau + dt) * (a1 - a0), atol=noise)


def test_compliant_mixer_needs_the_vehicle(params):
    quad = Quadrotor(params)
    nominal = (quad.nominal_rotor_positions(), quad.nominal_rotor_axes(), quad.spin, 0.01, 0.0, 1.0)
    with pytest.raises(SceneError, match="vehicle"):
        make_mixer("compliant", *nominal)
    with pytest.raises(SceneError, match="compliant"):
        make_mixer("other", *nominal)
    assert isinstance(mixer_for(quad, "compliant"), CompliantMixer)


def test_run_scenario_takes_the_compliant_mixer(tmp_path):
    """`run_scenario(..., mixer="compliant")` (what `softquad fly --mixer compliant` calls): with
    rigid arms the yaw turn is flown exactly as with the morphing mixer."""
    from softquad.quad.runner import run_scenario

    a = run_scenario("yaw", tmp_path / "c", mixer="compliant", duration=1.3, plots=False)
    b = run_scenario("yaw", tmp_path / "m", mixer="morphing", duration=1.3, plots=False)
    assert a["mixer"] == "compliant" and b["mixer"] == "morphing"
    assert a["max_attitude_error_deg"] > 1e-3  # the turn has started
    for key in ("rms_position_error_m", "rms_attitude_error_deg", "peak_thrust_n"):
        assert a[key] == pytest.approx(b[key], rel=1e-9, abs=1e-15)


def test_quasi_static_fem_arms_fly_with_the_compliant_mixer(tmp_path):
    """FEM arms take D from settled differences at the start (one static solve per rotor). On
    the tiny mesh the correction is about 1 % of the geometry's (its arms barely lean), so
    hover-morphing flies as with the morphing mixer (measured: rms attitude error 0.00409 against
    0.00406 deg over 0.5 s)."""
    from softquad.quad.fem_arms import QuasiStaticArms
    from softquad.quad.runner import run_scenario

    assert isinstance(make_compliance(QuasiStaticArms.__new__(QuasiStaticArms)), SettledDifferenceCompliance)
    runs = {
        m: run_scenario(
            "hover-morphing",
            tmp_path / m,
            mixer=m,
            arms="quasi-static",
            level="tiny",
            update_every=25,
            duration=0.5,
            plots=False,
        )
        for m in ("compliant", "morphing")
    }
    a, b = runs["compliant"], runs["morphing"]
    assert a["mixer"] == "compliant"
    assert 0 < a["rms_attitude_error_deg"] == pytest.approx(b["rms_attitude_error_deg"], rel=0.1)
    assert a["max_position_error_m"] < 1e-5


# ------------------------------------------------------------------ ROM arms (tiny mesh)
@pytest.fixture(scope="module")
def rom_quad(params, request):
    from test_quad_rom_arms import TEST_BUILD, TEST_TRAINING

    from softquad.quad.rom_arms import RomArms
    from softquad.reduced.arm_rom import cached_arm_rom

    root = request.config.cache.mkdir("softquad_tiny_flight_rom")
    rom = cached_arm_rom(root, "tiny", 1, training=TEST_TRAINING, build=TEST_BUILD, show_progress=False)
    # tight static solves: the differences below resolve D to ~1e-8 of its size
    return Quadrotor(params, RomArms(params, level="tiny", rom=rom, rtol=1e-11))


def test_rom_tangent_correction_matches_settled_differences(rom_quad):
    """Compliance eq. (3)-(5) through the reduced tangent against central differences of the
    settled wrench (measured agreement 2e-8 of max|D|; the tolerance is 1e-6)."""
    quad = rom_quad
    comp = make_compliance(quad.arms)
    assert isinstance(comp, RomArmCompliance)
    D = comp.correction(quad, quad.rotor_thrusts())
    expected = central_correction(quad)
    scale = np.abs(expected).max()
    k = quad.params.rotor.torque_to_thrust_m
    B = allocation_matrix(quad.rotor_positions(), quad.rotor_axes(), quad.spin, k)
    assert scale > 0.01 * np.abs(B).max()  # the lateral lean of the axes: a real correction
    np.testing.assert_allclose(D, expected, atol=1e-6 * scale)
    # the yaw row, the one that matters on the coarse arms, entry by entry
    np.testing.assert_allclose(D[5], expected[5], rtol=1e-4)


def test_generic_differences_match_the_rom_tangent(rom_quad):
    quad = rom_quad
    T = quad.rotor_thrusts()
    D_rom = RomArmCompliance(quad.arms).correction(quad, T)
    D_fd = SettledDifferenceCompliance(step=1e-4).correction(quad, T)
    # forward differences of relative step 1e-4: a first-order truncation error of that size
    # (measured 1.0e-4 of max|D|)
    np.testing.assert_allclose(D_fd, D_rom, atol=5e-4 * np.abs(D_rom).max())


# ------------------------------------------------------------------ coarse arms in flight
@pytest.fixture(scope="module")
def coarse_flight_rom(request):
    """The coarse flight ROM (softquad.reduced.arm_rom.flight_rom's settings) in pytest's cache:
    built on first use (about 4 min), then read."""
    from softquad.reduced.arm_rom import FLIGHT_BUILD, FLIGHT_TRAINING, cached_arm_rom

    root = request.config.cache.mkdir("softquad_coarse_flight_rom")
    return cached_arm_rom(
        root, "coarse", 1, training=FLIGHT_TRAINING, build=FLIGHT_BUILD, show_progress=False
    )


@pytest.mark.slow  # ~1 min of CPU (the trims and 2 x 0.5 s of flight), ~5 min when the ROM is built
def test_coarse_yaw_turn_reversed_with_morphing_tracked_with_compliant(params, coarse_flight_rom):
    """Issue 8's divergence. On the coarse ROM arms (rotors tilted 24 deg at the trim) the
    yaw scenario's turn (0 -> 90 deg, minimum jerk over 2 s), flown from its start: 0.5 s in,
    with the morphing mixer the vehicle has yawed the wrong way (measured -53 deg against the
    reference's +9.3 deg; it goes on to 180 deg of error), with the compliant mixer it tracks
    (8.6 deg, attitude error at most 0.91 deg)."""
    from softquad.quad.flight import fly
    from softquad.quad.rom_arms import RomArms
    from softquad.quad.trajectory import SmoothTransfer

    arms = RomArms(params, level="coarse", rom=coarse_flight_rom, arm_every=5)
    quad = Quadrotor(params, arms)
    start = quad.hover_state(np.zeros(3))
    turn = SmoothTransfer(np.zeros(3), np.zeros(3), 0.0, 2.0, 0.0, np.pi / 2)
    final = {}
    for kind in ("morphing", "compliant"):
        quad.reset(start)
        log = fly(quad, turn, 0.5, kind)
        q = log.quaternion[-1]
        final[kind] = (np.degrees(2 * np.arctan2(q[3], q[0])), log.attitude_error_deg.max())
    print("yaw after 0.5 s (deg), max attitude error (deg):", final)
    yaw_ref = np.degrees(turn(0.5).yaw)
    assert yaw_ref > 5.0
    assert final["morphing"][0] < 0.0 and final["morphing"][1] > 30.0  # the other way, and far
    assert final["compliant"][0] == pytest.approx(yaw_ref, abs=0.15 * yaw_ref)
    assert final["compliant"][1] < 1.5
