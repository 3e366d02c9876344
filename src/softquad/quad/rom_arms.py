"""Reduced-order soft arms for the flying vehicle: RomArms, the four arms on one ROM basis.

Each arm k is the reduced state (a_k, v_k) of one ROM (softquad.reduced) of the flying arm in
its own frame (softquad.quad.rom_arm_ops: the operators, exact for the reconstructed field),
placed on the hub as FemArms places its meshes: x_hub = o_k + R_k x_arm. The motor and
propeller are the point mass on the tip face, inside the arm's consistent mass, as in FemArms
(lumped_mass is zero). Per arm, in the arm frame (R = R_k, o = o_k; hub motion: gravity g, origin
acceleration a_O, angular velocity w, angular acceleration alpha, all hub frame):

  f(a) = B R^T (g - a_O - alpha x o - w x (w x o)) + sum_lm A_lm (e_lm + C_lm a)
         - (2/h) sum_lm [w_k]_lm C_lm (a - a0) + V_t^T F_rotor(x_t(a)),
  A = -[alpha_k] - [w_k]^2,  w_k = R^T w,  alpha_k = R^T alpha,

the reduced consistent loads of softquad.physics.frame (uniform acceleration with gravity,
Euler, centrifugal, Coriolis with implicit Euler's v = (x - x0)/h) and the follower rotor loads
(thrust along the deformed tip axis, drag couple). One step is one converged implicit Euler
step of all four arms together,

  g_int(a) + M_r (a - a0 - h v0) / h^2 - f(a) - U K^-1 U^T (a - a0 - h v0) / h^2 = 0,

with g_int the ECSW elastic + pressure gradient (ReducedModel.potential). The last term is
the hub coupling of FemArms (couple_to_hub): the hub's reaction to the arms' own acceleration,
implicit, with U = Phi^T M B(x_old) (4r x 6, from RomArmOperators.rigid_rows) and K the locked
inertia. The Newton matrix, H + M_r/h^2 - df/da - U K^-1 U^T/h^2, is not symmetric (follower
loads, Euler, Coriolis): it is inverted once per step (4r unknowns). The elastic and pressure
tangent H (the costly part, ~7 ms per arm) and the rotor-load Jacobian are kept between steps
(chord Newton) and refreshed when |R| contracts by less than `contraction` per iteration;
the cheap parts (mass, frame terms, coupling) are rebuilt every step (the solver:
softquad.quad.rom_arm_newton).

The root wrench is the FEM one (softquad.quad.arm_system.ArmSystem.root_wrench) evaluated
from reduced quantities: minus the sums over all nodes of inertia and external loads (their
resultants follow from the mass moments of the reconstructed field, ArmInertia), plus the
coupling's d'Alembert load, exactly as FemArms. Elastic and pressure forces are left out, as
there: for the reconstructed field their resultants vanish identically.

`arm_every = N > 1` steps the arms every N vehicle steps with h = N dt and moves the shape
linearly from the last solution to the new one over the following N steps (velocity
(a_new - a_old) / (N dt), consistent with the positions); the external part of the root
wrench is re-evaluated every step, the inertia and coupling part of the block is held.

Cost. Everything a control step computes is compiled (numba): the Newton loop
(softquad.quad.rom_newton_kernel), the moments, rigid rows, frame loads, coupling matrix,
rotor poses and external wrench (softquad.quad.rom_coupling_kernel), the held wrench
(softquad.quad.rom_step_kernel); only the rare tangent refresh runs in NumPy. The NumPy
versions are kept as the reference (_solve_reference, _arm_loads_reference,
softquad.quad.rom_arms_reference) and tested equal to round-off.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from softquad.arm.scene import quad_placements
from softquad.errors import ConvergenceError, SceneError
from softquad.model.state import State
from softquad.quad import rom_coupling_kernel as ck
from softquad.quad import rom_step_kernel as rsk
from softquad.quad import vehicle_kernel as vk
from softquad.quad.arms import ArmInertia, ArmStepResult, HubMotion
from softquad.quad.coupling import spatial_inertia
from softquad.quad.mass import MassProperties
from softquad.quad.params import VehicleParams
from softquad.quad.rom_arm_newton import RomArmsNewton
from softquad.quad.rom_arm_ops import RomArmOperators, flight_reduced_model
from softquad.quad.rotation import hat
from softquad.reduced.model_file import ReducedModelFile

__all__ = ["RomArms"]


class RomArms(RomArmsNewton):
    """Four reduced-order arms in the hub frame (module docstring). rom: a ROM folder or file
    of the single arm at `level` (default: softquad.reduced.arm_rom.default_rom(level))."""

    carries_rotor_loads = True

    def __init__(
        self,
        params: VehicleParams,
        level: str = "coarse",
        rom: str | Path | ReducedModelFile | None = None,
        arm_every: int = 1,
        rtol: float = 1e-6,
        contraction: float = 0.5,
        max_iterations: int = 40,
    ):
        layout = params.arms
        if layout.count != 4:
            raise SceneError(f"ROM arms: the PMSQ has 4 arms, the vehicle {layout.count}")
        if np.any(layout.motor_offset_m):
            raise SceneError("ROM arms put the motor on the tip face; set arms.motor_offset_m = [0, 0, 0]")
        if int(arm_every) < 1:
            raise SceneError(f"ROM arms: arm_every must be an integer >= 1, got {arm_every}")
        if rom is None:
            from softquad.reduced.arm_rom import default_rom

            rom = default_rom(level)
        self.system, self.model = flight_reduced_model(params, level, rom)
        self.ops = RomArmOperators(self.system, self.model)
        # The size of a (mass-weighted units): sqrt(arm mass) x the arm's length scale, as
        # RomArmPlant; Newton steps below 1e-12 of it are round-off.
        self._length_scale = float(np.sqrt(self.ops.mass) * self.system.length_scale)
        self.n_arms, self.level, self.r = 4, level, self.ops.r
        self.arm_every = int(arm_every)
        self.rtol, self.contraction, self.max_iterations = (
            float(rtol),
            float(contraction),
            int(max_iterations),
        )
        pl = quad_placements(4, layout.frame_radius_m)
        self.rotations = np.array([p.rotation() for p in pl])
        self.offsets = np.array(
            [np.zeros(3) if p.offset_m is None else np.asarray(p.offset_m, float) for p in pl]
        )
        self.hub: MassProperties | None = None
        self._hub_spatial = np.zeros((6, 6))  # spatial_inertia(hub), the constant part of K
        self._kernel_constant: tuple | None = None  # the potential's constant kernel arguments
        self._pairs = np.ascontiguousarray(self.ops.pairs_local, np.int64)
        self._load_local = np.ascontiguousarray(self.ops.load_local, np.int64)
        self.iterations = 0  # Newton iterations and tangent refreshes so far (diagnostics)
        self.refreshes = 0
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        z = np.zeros((4, self.r))
        self.a, self.v = z.copy(), z.copy()
        self.pressures = np.zeros((4, 4))
        self.time = 0.0
        self._slow: np.ndarray | None = None  # (4, r, r) kept H - dF_rotor/da
        self._block: dict | None = None  # arm_every > 1: the current block
        self._inertia: ArmInertia | None = None
        self._last_loads: np.ndarray | None = None  # the loads of the last settle (ramp start)
        self._poses: tuple | None = None
        self._coupling: tuple | None = None  # (rigid rows at a0, locked inertia) of the last step
        self._tips: tuple | None = None  # (a, tip displacements at a)

    def warm_up(self) -> None:
        """Load the compiled kernels of a step that a settle does not call (SoftStep.warm_up);
        pure calls on the current state, nothing is kept."""
        ops, a = self.ops, self.a
        rows = self._rigid_rows_all(a)
        K = vk.locked_inertia(np.eye(6), 1.0, np.zeros(3), np.zeros((3, 3)))
        ck.coupling_matrix(ops.reduced_mass, 1e-3, rows, K)
        rsk.held_wrench(
            a, a, np.zeros_like(a), 1e-3, rows, K, True, np.zeros(3), self.rotations, self.offsets,
            ops.B, ops.L0, ops.Leps, ops.mass, ops.S0, ops.flat_e, ops.C9, ops.G0,
        )  # fmt: skip
        self.tip_displacements()

    def couple_to_hub(self, hub: MassProperties | None) -> None:
        """Solve each step with the hub's six DOFs implicit (module docstring; as FemArms)."""
        self.hub = hub
        self._hub_spatial = spatial_inertia(hub) if hub is not None else np.zeros((6, 6))

    def save_state(self) -> dict:
        s = {"a": self.a.copy(), "v": self.v.copy(), "time": self.time, "pressures": self.pressures.copy()}
        if self._slow is not None:
            s["slow"] = self._slow.copy()
        if self._block is not None:
            s.update({f"block_{k}": np.array(v) for k, v in self._block.items()})
        return s

    def restore_state(self, saved: dict) -> None:
        self.a, self.v = np.array(saved["a"], float), np.array(saved["v"], float)
        self.time = float(saved["time"])
        self.pressures = np.array(saved["pressures"], float)
        self._slow = np.array(saved["slow"], float) if "slow" in saved else None
        keys = [k for k in saved if k.startswith("block_")]
        self._block = {k[6:]: np.array(saved[k]) for k in keys} or None
        self._inertia = None

    # ------------------------------------------------------------------ geometry
    def _to_hub(self, k: int, x: np.ndarray) -> np.ndarray:
        return self.offsets[k] + x @ self.rotations[k].T

    def _rotor_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(points, axes) of the rotors, hub frame; cached for the current a (the vehicle asks
        for them several times per step); compiled (rom_coupling_kernel.rotor_poses)."""
        if self._poses is None or self._poses[0] is not self.a:
            ops = self.ops
            pts, axes = ck.rotor_poses(
                self.a, ops.xt0, ops.Vt, self._pairs, self._load_local, self.rotations, self.offsets
            )
            self._poses = (self.a, pts, axes)
        return self._poses[1], self._poses[2]

    def rotor_positions(self) -> np.ndarray:
        return self._rotor_poses()[0].copy()

    def rotor_axes(self) -> np.ndarray:
        return self._rotor_poses()[1].copy()

    def lumped_mass(self) -> MassProperties:
        return MassProperties.zero()

    def mass_kg(self) -> float:
        return 4.0 * self.ops.mass

    def tip_displacements(self) -> np.ndarray:
        """(4, 3) m, arm frames; cached for the current a (logged and returned every step)."""
        if self._tips is None or self._tips[0] is not self.a:
            m = self.model
            self._tips = (self.a, self.a @ m.tip_rows[:3].T + m.tip_constant[0])
        return self._tips[1].copy()

    def positions(self) -> np.ndarray:
        """(4 n, 3) reconstructed nodal positions, hub frame (arm 1 first, as FemArms)."""
        return np.vstack([self._to_hub(k, self.model.positions(self.a[k])) for k in range(4)])

    def velocities(self) -> np.ndarray:
        """(4 n, 3) reconstructed nodal velocities relative to the hub, hub frame."""
        return np.vstack([self.model.velocities(self.v[k]) @ self.rotations[k].T for k in range(4)])

    def full_state(self) -> State:
        """The reconstructed full State of the four arms (hub frame), for output and checks."""
        return State(self.positions(), self.velocities(), self.time, None)

    def mesh(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(points (n, 3) m and rest points, hub frame; tets (k, nn) global; part (k,) = arm 1..4)."""
        bodies = self.system.model.bodies
        n = self.system.n_nodes
        tets, parts, rest = [], [], []
        for k in range(4):
            off = k * n
            for b in bodies:
                tets.append(b.mesh.tets + off)
                parts.append(np.full(b.mesh.n_tets, k + 1))
                off += b.mesh.n_nodes
            rest.append(self._to_hub(k, self.system.rest_positions))
        return self.positions(), np.vstack(rest), np.vstack(tets), np.concatenate(parts)

    # ------------------------------------------------------------------ inertia
    def _arm_inertia(self, a: np.ndarray, v: np.ndarray, b: np.ndarray | None = None) -> ArmInertia:
        """Moments of the four arms at a (velocities v), hub frame; b: second positions for the
        cross second moment sum m_ij x_i(a) x_j(b)^T (default a). Compiled
        (rom_coupling_kernel.arm_moments: the vehicle asks for this every step)."""
        ops = self.ops
        s, G, q, h, N = ck.arm_moments(
            a, v, a if b is None else b, self.rotations, self.offsets, ops.mass, ops.S0, ops.B,
            ops.flat_e, ops.C9, ops.G0,
        )  # fmt: skip
        return ArmInertia(4 * ops.mass, s, G, q, h, N)

    def inertia(self) -> ArmInertia:
        if self._inertia is None:
            self._inertia = self._arm_inertia(self.a, self.v)
        return self._inertia

    def _rigid_rows_all(self, A: np.ndarray) -> np.ndarray:
        """(4, 6, r): _rigid_rows_hub of every arm at the rows of A, compiled."""
        ops = self.ops
        return ck.rigid_rows_hub(A, self.rotations, self.offsets, ops.B, ops.L0, ops.Leps)

    def _rigid_rows_hub(self, k: int, a: np.ndarray) -> np.ndarray:
        """(6, r) of arm k, hub frame: [sum (M V d) ; sum x_hub x (M V d)] about the hub origin."""
        P = self.ops.rigid_rows(a)
        R, o = self.rotations[k], self.offsets[k]
        F = R @ P[:3]
        return np.vstack([F, hat(o) @ F + R @ P[3:]])

    # ------------------------------------------------------------------ root wrench
    def _external_wrench(self, motion: HubMotion, thrusts, torques, inert: ArmInertia) -> np.ndarray:
        """(6,) resultant and moment about the hub origin of every external nodal load: the
        uniform field, Euler, centrifugal and Coriolis (from the moments) and the rotor loads;
        compiled (rom_coupling_kernel.external_wrench)."""
        b = np.asarray(motion.gravity, float) - np.asarray(motion.linear_acceleration, float)
        pts, axes = self._rotor_poses()
        return ck.external_wrench(
            b, np.asarray(motion.angular_acceleration, float), np.asarray(motion.angular_velocity, float),
            float(inert.mass), inert.first_moment, inert.second_moment, inert.linear_momentum,
            inert.velocity_moment, pts, axes, np.asarray(thrusts, float), np.asarray(torques, float),
        )  # fmt: skip

    def _result(self, W: np.ndarray) -> ArmStepResult:
        return ArmStepResult(W[:3].copy(), W[3:].copy(), self.tip_displacements())

    # ------------------------------------------------------------------ ArmSet
    def settle(
        self, motion: HubMotion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa
    ) -> ArmStepResult:
        p = np.asarray(cavity_pressures_pa, float).reshape(4, 4)
        target = _loads(motion, rotor_thrusts_n, rotor_torques_nm, p)
        start = self._last_loads if self._last_loads is not None else np.zeros_like(target)
        a0 = self.a.copy()
        # Continuation from the last loads applied: a failed increment is halved (down to
        # 1/1024 of the way), a converged one doubles the next.
        level, inc = 0.0, 1.0
        while level < 1.0:
            trial = min(level + inc, 1.0)
            keep = self.a.copy()
            try:
                motion_t, thrusts_t, torques_t, p_t = _unpack(start + trial * (target - start))
                self.a = self._solve(motion_t, thrusts_t, torques_t, p_t, None)
                level, inc = trial, 2.0 * inc
            except ConvergenceError:
                self.a, self._slow = keep, None
                inc *= 0.5
                if inc < 1.0 / 1024:
                    self.a = a0
                    raise
        self._last_loads = target
        self.v = np.zeros_like(self.a)
        self.pressures = p.copy()
        self._inertia = None
        self._block = None
        return self._result(self._external_wrench(motion, rotor_thrusts_n, rotor_torques_nm, self.inertia()))

    def step(
        self, motion: HubMotion, rotor_thrusts_n, rotor_torques_nm, cavity_pressures_pa, dt
    ) -> ArmStepResult:
        p = np.asarray(cavity_pressures_pa, float).reshape(4, 4)
        if self.arm_every == 1:
            held = self._implicit_step(motion, rotor_thrusts_n, rotor_torques_nm, p, dt)
        else:
            held = self._block_step(motion, rotor_thrusts_n, rotor_torques_nm, p, dt)
        self.time += dt
        self.pressures = p.copy()
        W = self._external_wrench(motion, rotor_thrusts_n, rotor_torques_nm, self.inertia())
        return self._result(W + held)

    def _implicit_step(self, motion, thrusts, torques, p, h) -> np.ndarray:
        """One implicit Euler step of size h; sets (a, v); returns the inertia + coupling
        part (6,) of the root wrench (module docstring)."""
        a0, v0 = self.a.copy(), self.v.copy()
        old = self.inertia()
        a1 = self._solve(motion, thrusts, torques, p, h)
        d = a1 - a0 - h * v0
        rows0, K, coupled = np.zeros((4, 6, self.r)), np.eye(6), False
        if self.hub is not None and self._coupling is not None:  # (rows at a0, K) of _prepare
            (rows0, K), coupled = self._coupling, True
        ops = self.ops
        held = rsk.held_wrench(
            a1, a0, d, float(h), rows0, K, coupled, old.first_moment, self.rotations,
            self.offsets, ops.B, ops.L0, ops.Leps, ops.mass, ops.S0, ops.flat_e, ops.C9, ops.G0,
        )  # fmt: skip
        self.a, self.v = a1, (a1 - a0) / h
        self._inertia = None
        return held

    def _block_step(self, motion, thrusts, torques, p, dt) -> np.ndarray:
        N = self.arm_every
        blk = self._block
        if blk is None or int(blk["since"]) >= N:
            a_from = self.a.copy()
            held = self._implicit_step(motion, thrusts, torques, p, N * dt)
            blk = {"from": a_from, "to": self.a.copy(), "vel": self.v.copy(), "held": held, "since": 0}
        blk["since"] = int(blk["since"]) + 1
        s = blk["since"] / N
        self.a = blk["from"] + s * (blk["to"] - blk["from"])
        self.v = np.array(blk["vel"], float)
        self._block = blk
        self._inertia = None
        return np.array(blk["held"], float)


def _loads(motion: HubMotion, thrusts, torques, pressures) -> np.ndarray:
    """The loads of a solve as one vector (for the load ramp of settle)."""
    return np.concatenate(
        [
            motion.linear_acceleration,
            motion.angular_velocity,
            motion.angular_acceleration,
            motion.gravity,
            np.asarray(thrusts, float),
            np.asarray(torques, float),
            np.asarray(pressures, float).ravel(),
        ]
    )


def _unpack(x: np.ndarray):
    motion = HubMotion(x[0:3], x[3:6], x[6:9], x[9:12])
    return motion, x[12:16], x[16:20], x[20:36].reshape(4, 4)
