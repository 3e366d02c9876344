"""The reduced arm's operators for flight: one PMSQ arm on a ROM basis, in its own arm frame.

The flying arm differs from the arm a ROM is trained on (softquad.reduced.arm_rom) only by the
motor + propeller point mass on its tip face and by zero model gravity (the vehicle passes
gravity with the hub's motion, as softquad.quad.fem_arms does). Neither enters the ECSW
potential (elasticity and cavity pressure), so the basis Phi and the weights carry over;
`flight_reduced_model` checks that the two models agree in every other hash component
(mesh, materials, constraints, cavities, block densities) and refuses otherwise. Everything
mass-related is recomputed here from the flight model's consistent mass M = m (x) I3 (the
point mass included), exactly, once:

  V = T Phi (3n x r), x(a) = x0 + V a, x0 = X + c (positions of the reduced state a);
  V_l = V[l::3] (n x r), the l-th Cartesian rows;
  M_r  = sum_l V_l^T m V_l                 the reduced mass;
  C_lm = V_l^T m V_m   (3, 3, r, r)         so that x^T (m (x) E_lm) y = (x0 + V a)^T ... exactly;
  e_lm = V_l^T m x0_m  (3, 3, r);  G0_lm = x0_l^T m x0_m;  S0 = sum m x0;  B = V^T M (1 (x) I3).

With these, for any 3 x 3 matrix A, Phi^T M (I (x) A) x(a) = sum_lm A_lm (e_lm + C_lm a): the
reduced consistent load of the rotating-frame fields (centrifugal A = -[w]^2, Euler -[alpha],
Coriolis -2 [w] on V v), and the mass moments of the reconstructed field,
  sum_ij m_ij x_i x_j^T = G0 + (e_ml + e_lm) . a + a^T C_lm a,
  sum_ij m_ij x_i v_j^T = e_ml . v + a^T C_lm v,
which are the FE field's exact moments (softquad.quad.arm_system.ArmSystem.inertia) for the
reconstructed nodes.

The rotor loads act on the reconstructed tip face (the spine's tip-face nodes, as FemArms):
the thrust T n(x) shared by the face nodes (softquad.physics.follower) and the drag couple
Q n (softquad.quad.follower_couple), with n the summed bottom-to-top lines of the face. Their
reduced load is V_t^T F(x_t) and their Jacobian V_t^T (dF/dx_t) V_t (V_t: the face rows of V),
not symmetric.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from softquad.arm.scene import ArmScene, build_arm_scene
from softquad.errors import SceneError
from softquad.physics.follower import FollowerForceTerm
from softquad.physics.frame import nodal_mass
from softquad.quad.fem_arms import tip_face_nodes
from softquad.quad.follower_couple import FollowerCoupleTerm
from softquad.quad.params import VehicleParams
from softquad.quad.rotation import cross
from softquad.reduced.model_file import ReducedModelFile, load_reduced_model
from softquad.reduced.online import ReducedModel
from softquad.reduced.system_hash import system_model_hash
from softquad.system.system import System

__all__ = ["RomArmOperators", "flight_arm_scene", "flight_reduced_model", "LEVI_CIVITA"]

#: eps[k, l, m], the Levi-Civita symbol: (a x b)_k = eps_klm a_l b_m.
LEVI_CIVITA = np.zeros((3, 3, 3))
for _k, _l, _m in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    LEVI_CIVITA[_k, _l, _m], LEVI_CIVITA[_k, _m, _l] = 1.0, -1.0

# The hash components that may differ between the ROM's training arm and the flying arm.
_ALLOWED = {"gravity", "densities"}


def flight_arm_scene(params: VehicleParams, level: str, order: int = 1) -> ArmScene:
    """One flying arm in its own frame: the motor + propeller on the tip face, zero gravity."""
    geometry = dataclasses.replace(params.arms.geometry, tip_mass_kg=params.rotor.mass_kg)
    return build_arm_scene(geometry, level, params.arms.materials, n_arms=1, order=order, gravity=np.zeros(3))


def flight_reduced_model(
    params: VehicleParams, level: str, rom: str | Path | ReducedModelFile, order: int = 1
) -> tuple[System, ReducedModel]:
    """The flight arm's System and the ReducedModel of `rom` on it (module docstring)."""
    rom_file = rom if isinstance(rom, ReducedModelFile) else load_reduced_model(Path(rom))
    system = System(flight_arm_scene(params, level, order).model)
    native = System(
        build_arm_scene(params.arms.geometry, level, params.arms.materials, n_arms=1, order=order).model
    )
    h_rom, h_native, h_flight = rom_file.model_hash, system_model_hash(native), system_model_hash(system)
    if h_rom.total != h_native.total:
        from softquad.reduced.fingerprint import check_model_hash

        check_model_hash(h_rom, h_native, where="the flight arm's reduced model")
    differ = {k for k in h_native.components if h_native.components[k] != h_flight.components.get(k)}
    blocks_n = {t.name: t.density for t in native.elastic_terms}
    blocks_f = {t.name: t.density for t in system.elastic_terms}
    if differ - _ALLOWED or blocks_n != blocks_f:
        raise SceneError(
            f"the flying arm differs from the ROM's training arm in {sorted(differ - _ALLOWED)} (or its "
            "block densities); build a reduced model for this arm (softquad.reduced.arm_rom)"
        )
    return system, ReducedModel(system, rom_file, check_hash=False)


class RomArmOperators:
    """The precomputed reduced operators of one flying arm (module docstring), arm frame, SI."""

    def __init__(self, system: System, model: ReducedModel):
        self.system, self.model = system, model
        r = self.r = model.r
        V = model.V
        n = system.n_nodes
        self.x0 = system.rest_positions + model.c.reshape(n, 3)  # (n, 3) positions at a = 0
        m = nodal_mass(system.mass_full)
        Vl = [np.ascontiguousarray(V[c::3]) for c in range(3)]  # (n, r) each
        mV = [np.asarray(m @ Vl[c]) for c in range(3)]
        mx = np.asarray(m @ self.x0)  # (n, 3)
        self.C = np.array([[Vl[i].T @ mV[j] for j in range(3)] for i in range(3)])  # (3, 3, r, r)
        self.e = np.array([[Vl[i].T @ mx[:, j] for j in range(3)] for i in range(3)])  # (3, 3, r)
        self.G0 = self.x0.T @ mx  # (3, 3)
        mu = np.asarray(m.sum(axis=1)).ravel()
        self.mass = float(mu.sum())
        self.S0 = mu @ self.x0
        self.B = np.array([Vl[i].T @ mu for i in range(3)]).T  # (r, 3) = V^T M (1 (x) I3)
        self.reduced_mass = self.C[0, 0] + self.C[1, 1] + self.C[2, 2]
        self.reduced_mass = 0.5 * (self.reduced_mass + self.reduced_mass.T)
        # Moments of a field V d about the origin, linear in a: row k of sum_i x_i x (M V d)_i
        # is sum_lm eps_klm (e_ml + C_lm^T a) . d.
        self.L0 = np.einsum("klm,mlr->kr", LEVI_CIVITA, self.e)  # (3, r)
        self.Leps = np.einsum("klm,lmij->kij", LEVI_CIVITA, self.C)  # (3, r, r): row a^T Leps[k]
        self.flat_C = self.C.reshape(9, r * r)
        self.C9 = np.ascontiguousarray(self.C.reshape(9, r, r))
        self.flat_e = self.e.reshape(9, r)
        self.stacked_C = np.ascontiguousarray(self.C.reshape(9, r, r).transpose(1, 0, 2).reshape(r, 9 * r))
        self._tip_face()

    # ------------------------------------------------------------------ the tip face
    def _tip_face(self) -> None:
        sys_ = self.system
        model = sys_.model
        nodes, pairs = tip_face_nodes(model, model.probes[0])
        # The follower terms on the face's own numbering 0..k-1 (they read x[face nodes]).
        face = np.unique(np.concatenate([nodes, pairs.ravel()]))
        index = np.searchsorted(face, nodes)
        pidx = np.searchsorted(face, pairs)
        self.face_nodes = face
        self.load_local = index
        self.thrust_term = FollowerForceTerm("thrust", 0, index, pidx)
        self.couple_term = FollowerCoupleTerm("drag", 1, index, pidx)
        dofs = (3 * face[:, None] + np.arange(3)).ravel()
        self.Vt = np.ascontiguousarray(self.model.V[dofs])  # (3k, r)
        self.xt0 = self.x0[face]
        self.pairs_local = pidx

    def face_positions(self, a: np.ndarray) -> np.ndarray:
        return self.xt0 + (self.Vt @ a).reshape(-1, 3)

    def rotor_point_axis(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotor point (the face nodes' centroid) and unit axis, arm frame."""
        xt = self.face_positions(a)
        n, _ = self.thrust_term.axis(xt)
        return xt[self.load_local].mean(axis=0), n

    def rotor_points_axes(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """rotor_point_axis of every arm at once (rows of a): (n_arms, 3) points and axes."""
        xt = self.xt0 + (a @ self.Vt.T).reshape(len(a), -1, 3)
        pairs = self.pairs_local
        S = (xt[:, pairs[:, 1]] - xt[:, pairs[:, 0]]).sum(axis=1)
        return xt[:, self.load_local].mean(axis=1), S / np.linalg.norm(S, axis=1, keepdims=True)

    def tip_load(self, a: np.ndarray, thrust: float, torque: float, jacobian: bool = False):
        """Reduced rotor load (r,) on the face and, with jacobian, d/da (r, r) (not symmetric)."""
        xt = self.face_positions(a)
        F = self.thrust_term.force(xt, thrust) + self.couple_term.force(xt, torque)
        f = self.Vt.T @ F.ravel()
        if not jacobian:
            return f, None
        J = self.thrust_term.jacobian(xt, thrust)
        if torque != 0.0:
            J = J + self.couple_term.jacobian(xt, torque)
        return f, self.Vt.T @ (J @ self.Vt)

    def tip_loads(self, a: np.ndarray, thrusts: np.ndarray, torques: np.ndarray) -> np.ndarray:
        """(n_arms, r): tip_load of every arm at once (rows of a), the same formulas
        (FollowerForceTerm.force, FollowerCoupleTerm.force) on stacked arrays."""
        n_arms = len(a)
        xt = self.xt0 + (a @ self.Vt.T).reshape(n_arms, -1, 3)
        pairs = self.pairs_local
        S = (xt[:, pairs[:, 1]] - xt[:, pairs[:, 0]]).sum(axis=1)
        n = S / np.linalg.norm(S, axis=1, keepdims=True)
        load = xt[:, self.load_local]
        d = load - load.mean(axis=1, keepdims=True)
        Ip = np.einsum("kmi,kmi->k", d, d)[:, None, None] * np.eye(3) - np.einsum("kmi,kmj->kij", d, d)
        w = np.asarray(torques, float)[:, None] * np.linalg.solve(Ip, n[:, :, None])[:, :, 0]
        F = np.zeros_like(xt)
        F[:, self.load_local] = (np.asarray(thrusts, float) / len(self.load_local))[:, None, None] * n[
            :, None, :
        ]
        F[:, self.load_local] += cross(w[:, None, :], d)
        return F.reshape(n_arms, -1) @ self.Vt

    # ------------------------------------------------------------------ linear fields
    def field_load(self, A: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Phi^T M (I (x) A) x(a) (r,): the consistent load of the field A x."""
        Af = np.asarray(A, float).ravel()
        return Af @ self.flat_e + (Af @ self.flat_C).reshape(self.r, self.r) @ a

    def field_matrix(self, A: np.ndarray) -> np.ndarray:
        """sum_lm A_lm C_lm (r, r): Phi^T M (I (x) A) V."""
        return (np.asarray(A, float).ravel() @ self.flat_C).reshape(self.r, self.r)

    # ------------------------------------------------------------------ moments
    def first_moment(self, a: np.ndarray) -> np.ndarray:
        return self.S0 + self.B.T @ a

    def cross_moment(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """sum_ij m_ij x_i(a) x_j(b)^T (3, 3): exact second moment of reconstructed fields."""
        r = self.r
        ea = self.flat_e @ a  # e_lm . a, (9,)
        eb = self.flat_e @ b
        quad = (self.flat_C.reshape(9, r, r) @ b) @ a  # a^T C_lm b
        return self.G0 + eb.reshape(3, 3).T + ea.reshape(3, 3) + quad.reshape(3, 3)

    def velocity_moment(self, a: np.ndarray, v: np.ndarray) -> np.ndarray:
        """sum_ij m_ij x_i(a) (V v)_j^T (3, 3)."""
        r = self.r
        ev = (self.flat_e @ v).reshape(3, 3).T  # e_ml . v at [l, m]
        quad = ((self.flat_C.reshape(9, r, r) @ v) @ a).reshape(3, 3)
        return ev + quad

    def rigid_rows(self, a: np.ndarray) -> np.ndarray:
        """(6, r) P(a): [sum_i (M V d)_i ; sum_i x_i(a) x (M V d)_i] = P(a) d, arm frame. Its
        transpose is Phi^T M B(x(a)), how a frame acceleration (a, alpha) loads the modes."""
        P = np.empty((6, self.r))
        P[:3] = self.B.T
        P[3:] = self.L0 + np.einsum("j,kjl->kl", a, self.Leps)
        return P
