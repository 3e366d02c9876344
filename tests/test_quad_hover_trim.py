"""The hover trim of a vehicle with soft arms (softquad.quad.hover_trim, issue 8).

The trim used to be the fixed point "allocate for the deformed rotor poses, settle, repeat".
Its error is multiplied by I - A^-1 J per iteration, and on the coarse arm mesh the yaw mode of
that matrix is 2.5: the iteration diverged until a static solve failed. The trim now solves
r(T) = A(x(T)) T - w = 0 by Newton's method.

* LeaningArms: a two-line compliant arm with the coarse mesh's mechanism. Each thrust axis
  leans tangentially in proportion to its rotor's drag torque, against it, so the thrust's
  yaw moment outweighs the drag torque's change; a small lean common to all arms stands for
  the meshes' chirality (the coarse arm bends 0.35 mm sideways under thrust alone). The fixed
  point's gain is then 1 - (1 + 2 x) / (1 + x) = 2.33 for x = -0.7, and the trim must still
  converge, to the analytic pair split.
* The coarse FEM arms (slow): the trim converges, balances the weight and the moments for the
  deformed poses, and the fixed point's gain there exceeds 1 (the cause of issue 8).
"""

from __future__ import annotations

import numpy as np
import pytest

from softquad.quad.allocation import allocation_matrix
from softquad.quad.arms import ArmStepResult, RigidArms
from softquad.quad.hover_trim import HoverTrimProblem, fixed_point_gain
from softquad.quad.params import load_vehicle
from softquad.quad.vehicle import Quadrotor

X = -0.7  # lean coefficient times lever and thrust: r c T (the module docstring's x)
CHIRAL_LEAN_RAD = 5e-4


class LeaningArms(RigidArms):
    """Rigid arms whose rotor axes lean tangentially by beta_i = beta_0 + c Q_i (rad), with Q_i
    the signed drag torque on the hub (N m): a compliant arm reduced to its yaw mechanism."""

    carries_rotor_loads = True

    def __init__(self, params, c_rad_per_nm: float, chiral_rad: float):
        super().__init__(params.arms, params.rotor)
        self.c, self.chiral = c_rad_per_nm, chiral_rad
        yaws = np.arctan2(self._positions[:, 1], self._positions[:, 0])
        self.tangents = np.stack([-np.sin(yaws), np.cos(yaws), np.zeros(4)], axis=1)
        self.settles = 0

    def settle(self, motion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa) -> ArmStepResult:
        beta = self.chiral + self.c * np.asarray(rotor_torques_nm, float)
        axes = np.array([0.0, 0.0, 1.0]) + np.tan(beta)[:, None] * self.tangents
        self._axes = axes / np.linalg.norm(axes, axis=1)[:, None]
        self.settles += 1
        return ArmStepResult(np.zeros(3), np.zeros(3), self.tip_displacements())

    def save_state(self) -> dict:
        return {"axes": self._axes.copy()}

    def restore_state(self, saved: dict) -> None:
        self._axes = saved["axes"].copy()


@pytest.fixture(scope="module")
def params():
    return load_vehicle("pmsq")


def leaning_arms(params) -> LeaningArms:
    T = params.paper_total_mass_kg * params.gravity_m_s2 / 4  # 2.45 N
    lever = float(np.linalg.norm(RigidArms.from_params(params).rotor_positions()[0]))
    # rotor i's yaw moment is s_i kappa T_i + r T_i beta_i = s_i kappa T_i (1 + r c T_i): x = r c T
    return LeaningArms(params, X / (lever * T), CHIRAL_LEAN_RAD)


def test_the_fixed_point_diverges_on_the_leaning_arms(params):
    """The mechanism: the gain of the old fixed point exceeds 1 (analytic 2.33 in the yaw mode)."""
    quad = Quadrotor(params, leaning_arms(params))
    gain = fixed_point_gain(HoverTrimProblem(quad), quad.last_trim.thrusts)
    expected = 1 - (1 + 2 * X) / (1 + X)
    assert np.abs(gain).max() == pytest.approx(expected, rel=0.05)
    assert np.abs(gain).max() > 1


def test_the_trim_converges_where_the_fixed_point_diverges(params):
    arms = leaning_arms(params)
    quad = Quadrotor(params, arms)  # raised SceneError ("did not settle") before the Newton trim
    trim = quad.last_trim
    T = trim.thrusts
    k = params.rotor.torque_to_thrust_m
    A = allocation_matrix(quad.rotor_positions(), quad.rotor_axes(), quad.spin, k)
    weight = quad.total_mass * params.gravity_m_s2
    np.testing.assert_allclose(A @ T, [weight, 0, 0, 0], atol=1e-12 * weight)
    np.testing.assert_allclose(quad.state.rotor_speeds**2 * params.rotor.thrust_coefficient, T, rtol=1e-14)
    # the arms are left settled at the returned thrusts
    fresh = leaning_arms(params)
    fresh.settle(None, T, quad.spin * k * T, None)
    np.testing.assert_allclose(arms.rotor_axes(), fresh.rotor_axes(), atol=1e-15)
    # The pair split that balances the chiral lean, to first order in the lean angles:
    # kappa (a - b)(1 + r c (a + b)) = -r beta_0 (a + b).
    a, b = T[0], T[1]
    assert T[2] == pytest.approx(a, rel=1e-12) and T[3] == pytest.approx(b, rel=1e-12)
    r = float(np.linalg.norm(quad.rotor_positions()[0, :2]))
    predicted = -r * CHIRAL_LEAN_RAD * (a + b) / (k * (1 + r * arms.c * (a + b)))
    assert a - b == pytest.approx(predicted, rel=0.05)
    assert abs(a - b) > 0.01  # a real split, not the symmetric start
    assert trim.settles < 40


def reference_static_tips(params, level, thrusts, torques, start=None, steps=8):
    """Tip displacements of the fixed-frame four-arm scene under gravity and these rotor loads:
    the plain System with the model's gravity (not ArmSystem's frame loads), as in
    test_quad_static_check's reference solve. From rest (start None), the thrust and drag are
    ramped in `steps` load steps; from `start` (node positions), one solve at the full loads."""
    import dataclasses

    from softquad.arm.scene import build_arm_scene
    from softquad.integrators import Static
    from softquad.model.state import Control
    from softquad.physics.follower import FollowerForceTerm
    from softquad.plants.fem import FemPlant
    from softquad.quad.fem_arms import tip_axis_pairs
    from softquad.quad.follower_couple import FollowerCoupleTerm
    from softquad.system import System

    geometry = dataclasses.replace(params.arms.geometry, tip_mass_kg=params.rotor.mass_kg)
    g = np.array([0.0, 0.0, -params.gravity_m_s2])
    scene = build_arm_scene(
        geometry, level, params.arms.materials, n_arms=4, frame_radius_m=params.arms.frame_radius_m, gravity=g
    )
    model = scene.model
    offsets = np.cumsum([0] + [b.mesh.n_nodes for b in model.bodies])
    index = {b.name: i for i, b in enumerate(model.bodies)}
    terms = []
    for k, (probe, pl) in enumerate(zip(model.probes, scene.placements, strict=True)):
        off = offsets[index[probe.body]]
        pts = pl.to_arm_frame(model.body(probe.body).mesh.points - pl.offset_m)
        nodes = np.asarray(probe.frame_nodes)
        pairs = tip_axis_pairs(pts, nodes) + off
        terms.append(FollowerForceTerm(f"t{k}", k, nodes + off, pairs))
        terms.append(FollowerCoupleTerm(f"q{k}", 4 + k, nodes + off, pairs))
    system = System(model, extra_terms=terms)
    state = system.rest_state()
    if start is not None:
        state = dataclasses.replace(state, positions=np.asarray(start, float).copy())
        steps = 1
    loads = np.concatenate([thrusts, torques])
    for s in np.linspace(1.0 / steps, 1.0, steps):
        state, report = Static().step(system, state, Control(np.zeros(16), s * loads), 0.0)
        report.raise_for_status()
    frames = np.array([pl.rotation() for pl in scene.placements])
    return FemPlant(system, None, state, scene.tip_probes, frames).tip_displacements()


@pytest.mark.slow  # ~40 s of CPU: the coarse trim (about 17 static solves) and its checks
def test_coarse_mesh_hover_trim(params):
    """Issue 8: the coarse four-arm vehicle trims; the trim balances the weight with zero moment for
    the deformed poses, its shape is the equilibrium of the plain fixed-frame System under
    the same rotor loads and gravity, and the old fixed point's gain there exceeds 1 (why it
    diverged). (From rest, the reference solve takes 8 load steps and ~4 min of CPU; it agreed
    with the trim's tips to 1e-7 m when run.)"""
    from softquad.quad.fem_arms import FemArms

    arms = FemArms(params, level="coarse")
    quad = Quadrotor(params, arms)
    thrusts, torques = quad.rotor_loads()
    weight = quad.total_mass * params.gravity_m_s2
    A = allocation_matrix(
        quad.rotor_positions(), quad.rotor_axes(), quad.spin, params.rotor.torque_to_thrust_m
    )
    np.testing.assert_allclose(A @ thrusts, [weight, 0, 0, 0], atol=1e-9 * weight)
    np.testing.assert_allclose(quad.root_force, [0.0, 0.0, quad.hub.mass * params.gravity_m_s2], atol=1e-6)
    tips = arms.tip_displacements()
    print(
        "coarse hover thrusts (N):", thrusts.round(5).tolist(), "tips (mm):", np.round(1e3 * tips, 3).tolist()
    )
    assert tips[:, 2].min() > 0.02  # the coarse arms bend up by centimetres
    expected = reference_static_tips(params, "coarse", thrusts, torques, start=arms.state.positions)
    np.testing.assert_allclose(tips, expected, atol=1e-7)
    gain = fixed_point_gain(HoverTrimProblem(quad), quad.last_trim.thrusts)
    print("fixed-point gain at the coarse trim:", np.round(gain, 3).tolist())
    assert np.abs(gain).max() > 1
