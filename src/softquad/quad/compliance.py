"""How the settled rotor wrench responds to the thrusts through the arms' deflection.

The compliant mixer (softquad.quad.sensitivity_mixer) allocates with dW/dT, the derivative of
the wrench the rotors deliver *once the arms have settled* under changed thrusts. With the arm
shape q (all arms), the body wrench about the vehicle's centre of mass c(q) is

    W(T, q) = B(q) T,   column i of B: [n_i(q) ; (p_i(q) - c(q)) x n_i(q) + s_i kappa n_i(q)]  (1)

(softquad.quad.allocation). Arm k settles in static equilibrium R_k(q_k, T_k) = 0 with

    R_k = g_int,k(q_k) - f_grav,k - T_k phi_k(q_k),                                        (2)

g_int the elastic + cavity pressure force, f_grav the (constant) gravity load, and T_k phi_k
the follower rotor load: thrust T_k along the deformed tip axis and drag couple s_k kappa T_k
about it (both linear in T_k, so phi_k is the load of 1 N of thrust with its couple).
Differentiating (2) at fixed pressures gives the arm's quasi-static sensitivity

    K_k dq_k/dT_k = phi_k,   K_k = dg_int,k/dq_k - T_k dphi_k/dq_k,                          (3)

K_k the static tangent with the follower load's (unsymmetric) Jacobian. Arm k's shape depends
on T_k alone (the hub held, as in the hover trim: softquad.quad.hover_trim), so

    dW/dT_k = b_k(q) + D_k,   D_k = (dW/dq_k) dq_k/dT_k,                                     (4)
    dW/dq_k = [T_k dn_k ; T_k (-[n_k]x dp_k + [p_k - c]x dn_k + s_k kappa dn_k) + [F]x dc]   (5)

with dp_k, dn_k, dc the derivatives of the rotor point, the unit axis n = S/|S| (dn = (I - n
n^T) dS/|S|) and the composite centre of mass along dq_k, and F = sum_i T_i n_i. (The centre of
mass term: every lever p_i - c shortens by dc, so the moment changes by sum_i T_i n_i x dc.)
The correction D (6 x n) is what the morphing mixer leaves out. Three sources of D:

* NoCompliance: rigid arms, D = 0 (the compliant mixer is then the morphing one).
* RomArmCompliance: RomArms, (3)-(5) in reduced coordinates q_k = a_k (r modes): K_k is the
  ECSW tangent (ReducedModel.tangent_parts, exact) minus V_t^T (dF/dx_t) V_t; one r x r solve
  per arm. dq/dT is refreshed every `refresh_every` control steps (default 10: 50 Hz at the
  500 Hz control rate) at the current shape, thrusts and pressures; that is the costly part,
  the four tangents and solves (coarse flight ROM, 28 modes: 0.12 s, loaded 2-core machine,
  provisional). (5) is evaluated every step (1.4 ms). The hub's motion (centrifugal and
  Euler loads) is left out of K: the static sensitivity is that of the hub held, as in the
  hover trim. Checked against central differences of the settled wrench to 2e-8 of max|D|
  (tests/test_quad_mixer_compliant.py).
* SettledDifferenceCompliance: any ArmSet that can settle and save/restore its state (FEM and
  quasi-static arms): D = J - B(q) from forward differences J of the settled wrench (1) over
  the thrusts, one static solve per rotor (the hover trim's difference Jacobian with all six
  rows), taken once where the vehicle is when the flight starts (its hover trim) and held.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from softquad.errors import SceneError
from softquad.quad.allocation import wrench_matrix
from softquad.quad.hover_trim import HoverTrimProblem
from softquad.quad.rotation import hat

__all__ = [
    "Compliance",
    "NoCompliance",
    "RomArmCompliance",
    "SettledDifferenceCompliance",
    "arm_pressures",
    "make_compliance",
    "settled_wrench_jacobian",
]


class Compliance(Protocol):
    name: str

    def correction(self, vehicle: Any, thrusts: np.ndarray) -> np.ndarray:
        """D (6, n): dW/dT - B(q) at the vehicle's current shape and thrusts (N)."""


def arm_pressures(arms: Any) -> np.ndarray:
    """(n_arms, 4) Pa: the cavity pressures the arms were last solved with."""
    if hasattr(arms, "pressures"):
        return np.asarray(arms.pressures, float).reshape(arms.n_arms, 4)
    plant = getattr(arms, "plant", None)
    if plant is not None and getattr(plant, "pressures", None) is not None:
        return np.asarray(plant.pressures, float).reshape(arms.n_arms, 4)
    return np.zeros((arms.n_arms, 4))


class NoCompliance:
    """Rigid arms: the wrench is B T exactly."""

    name = "rigid"

    def correction(self, vehicle: Any, thrusts: np.ndarray) -> np.ndarray:
        return np.zeros((6, vehicle.arms.n_arms))


class RomArmCompliance:
    """(3)-(5) for softquad.quad.rom_arms.RomArms (module docstring)."""

    name = "rom-tangent"

    def __init__(self, arms: Any, refresh_every: int = 10):
        if int(refresh_every) < 1:
            raise SceneError(f"compliant mixer: refresh_every must be >= 1 control step, got {refresh_every}")
        self.arms, self.refresh_every = arms, int(refresh_every)
        ops = arms.ops
        r = ops.r
        Vt = ops.Vt.reshape(-1, 3, r)  # (face nodes, 3, r)
        pairs = ops.pairs_local
        self.d_centroid = Vt[ops.load_local].mean(axis=0)  # (3, r): rotor point per unit a
        self.d_sum = (Vt[pairs[:, 1]] - Vt[pairs[:, 0]]).sum(axis=0)  # (3, r): S per unit a
        self.calls = 0
        self.solves = 0
        self.dq_dT: np.ndarray | None = None  # (n_arms, r)

    def sensitivities(self, thrusts: np.ndarray, spins: np.ndarray, kappa: float) -> np.ndarray:
        """dq_k/dT_k (n_arms, r) by (3) at the arms' current shape and pressures."""
        arms, ops = self.arms, self.arms.ops
        pressures = arm_pressures(arms)
        out = np.empty((arms.n_arms, ops.r))
        for k in range(arms.n_arms):
            a = arms.a[k]
            H_el, H_p = arms.model.tangent_parts(a, pressures[k])
            H = H_el if H_p is None else H_el + H_p
            torque = spins[k] * kappa * thrusts[k]
            _, J = ops.tip_load(a, float(thrusts[k]), float(torque), jacobian=True)
            phi, _ = ops.tip_load(a, 1.0, float(spins[k] * kappa))
            out[k] = np.linalg.solve(H - J, phi)
        self.solves += 1
        return out

    def shape_derivatives(self, vehicle: Any, thrusts: np.ndarray, kappa: float) -> np.ndarray:
        """dW/dq_k (n_arms, 6, r) by (5), hub (= body) axes, at the current shape."""
        arms, ops = self.arms, self.arms.ops
        lever = vehicle.rotor_positions()  # p_i - c
        axes = vehicle.rotor_axes()
        F = (thrusts[:, None] * axes).sum(axis=0)
        m_total = vehicle.total_mass
        spins = vehicle.spin
        out = np.empty((arms.n_arms, 6, ops.r))
        for k in range(arms.n_arms):
            R = arms.rotations[k]
            S = ops.xt0[ops.pairs_local[:, 1]] - ops.xt0[ops.pairs_local[:, 0]]
            S = S.sum(axis=0) + self.d_sum @ arms.a[k]
            n_loc = S / np.linalg.norm(S)
            dn = R @ ((np.eye(3) - np.outer(n_loc, n_loc)) @ self.d_sum) / np.linalg.norm(S)
            dp = R @ self.d_centroid
            dc = R @ ops.B.T / m_total
            n = axes[k]
            out[k, :3] = thrusts[k] * dn
            out[k, 3:] = thrusts[k] * (-hat(n) @ dp + hat(lever[k]) @ dn + spins[k] * kappa * dn)
            out[k, 3:] += hat(F) @ dc
        return out

    def correction(self, vehicle: Any, thrusts: np.ndarray) -> np.ndarray:
        thrusts = np.asarray(thrusts, float)
        kappa = vehicle.params.rotor.torque_to_thrust_m
        if self.dq_dT is None or self.calls % self.refresh_every == 0:
            self.dq_dT = self.sensitivities(thrusts, vehicle.spin, kappa)
        self.calls += 1
        G = self.shape_derivatives(vehicle, thrusts, kappa)
        return np.einsum("kir,kr->ik", G, self.dq_dT)


def settled_wrench_jacobian(vehicle: Any, thrusts: np.ndarray, step: float = 1e-4) -> np.ndarray:
    """J (6, n): forward differences of the settled wrench (1) over the thrusts (N), each static
    solve from the shape settled at `thrusts` (hub held, softquad.quad.hover_trim), relative step
    `step`; the arms are left as they were."""
    problem = HoverTrimProblem(vehicle, arm_pressures(vehicle.arms))
    kappa = problem.kappa
    T = np.asarray(thrusts, float)
    before = problem.save(T)

    def wrench(Ti: np.ndarray) -> np.ndarray:
        problem.residual(Ti)  # settles the arms under Ti
        return wrench_matrix(vehicle.rotor_positions(), vehicle.rotor_axes(), vehicle.spin, kappa) @ Ti

    W0 = wrench(T)
    base = problem.save(T)
    J = np.empty((6, len(T)))
    for i in range(len(T)):
        h = step * max(abs(T[i]), float(np.abs(T).mean()))
        Ti = T.copy()
        Ti[i] += h
        J[:, i] = (wrench(Ti) - W0) / h
        problem.restore(base)
    problem.restore(before)
    return J


class SettledDifferenceCompliance:
    """D = J - B(q) of the settled wrench at the first call (the flight's start), then held."""

    name = "settled-difference"

    def __init__(self, step: float = 1e-4):
        self.step = step
        self.D: np.ndarray | None = None

    def correction(self, vehicle: Any, thrusts: np.ndarray) -> np.ndarray:
        if self.D is None:
            T = np.asarray(thrusts, float)
            kappa = vehicle.params.rotor.torque_to_thrust_m
            J = settled_wrench_jacobian(vehicle, T, self.step)
            B = wrench_matrix(vehicle.rotor_positions(), vehicle.rotor_axes(), vehicle.spin, kappa)
            self.D = J - B
        return self.D


def make_compliance(arms: Any, refresh_every: int = 10) -> Compliance:
    """The compliance source for an ArmSet: rigid, ROM (analytic) or settled differences."""
    if not arms.carries_rotor_loads:
        return NoCompliance()
    from softquad.quad.rom_arms import RomArms

    if isinstance(arms, RomArms):
        return RomArmCompliance(arms, refresh_every)
    if hasattr(arms, "save_state") and hasattr(arms, "restore_state"):
        return SettledDifferenceCompliance()
    raise SceneError(
        f"compliant mixer: {type(arms).__name__} can neither give its tangent nor save and restore its "
        "state for a difference Jacobian; use --mixer morphing"
    )
