"""The Newton solve of the four reduced arms (the solver half of softquad.quad.rom_arms.RomArms).

One static solve, or one implicit Euler step of size h, of all four arms together (4r unknowns):

  g_int(a) + I (a - a0 - h v0) - f(a) = 0,   I = blockdiag(M_r) / h^2 - U K^-1 U^T / h^2,

with g_int the ECSW elastic and pressure gradient (ReducedModel.potential), f the frame and
rotor loads (rom_arms module docstring), U = Phi^T M B(x_old) and K the locked inertia (the
hub's six DOFs eliminated, as FemArms.couple_to_hub; no U term without a hub, none in statics).
The Newton matrix H - df/da + I is not symmetric (follower loads, Euler, Coriolis) and is
factored by a dense LU. Chord iterations: the costly part, the elastic + pressure tangent minus
the rotor-load Jacobian ("slow"), is kept across steps and refreshed when |R| contracts by
less than `contraction` per iteration or a line search fails; the cheap parts (mass, frame
terms, coupling) are rebuilt every step. The line search backtracks on the energy with the
non-conservative loads frozen at the iterate, as the full solver globalises follower loads
(softquad.solvers.newton).

RomArmsNewton is a mixin: it reads the arms' model, ops, rotations, offsets, state (a, v),
hub, rtol, contraction, max_iterations and the kept tangent `_slow` (declared below).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from softquad.errors import ConvergenceError
from softquad.quad import rom_coupling_kernel as ck
from softquad.quad import rom_newton_kernel as kern
from softquad.quad import vehicle_kernel as vk
from softquad.quad.arms import ArmInertia, HubMotion
from softquad.quad.mass import MassProperties
from softquad.quad.rom_arm_ops import RomArmOperators
from softquad.quad.rotation import cross, hat
from softquad.reduced.online import ReducedModel

__all__ = ["RomArmsNewton"]


class RomArmsNewton:
    """The solver methods of RomArms (module docstring)."""

    model: ReducedModel
    ops: RomArmOperators
    rotations: np.ndarray
    offsets: np.ndarray
    a: np.ndarray
    v: np.ndarray
    r: int
    time: float
    hub: MassProperties | None
    rtol: float
    contraction: float
    max_iterations: int
    iterations: int
    refreshes: int
    _slow: np.ndarray | None
    _coupling: tuple | None
    _kernel_constant: tuple | None
    _hub_spatial: np.ndarray
    _length_scale: float

    def inertia(self) -> ArmInertia:
        raise NotImplementedError

    def _rigid_rows_hub(self, k: int, a: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _rigid_rows_all(self, A: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    # ------------------------------------------------------------------ loads
    def _arm_loads(self, motion: HubMotion, h: float | None):
        """Per arm: the constant c_k and the matrix F_k of the frame loads c + F a (arm frame,
        Coriolis from a0 = self.a with 1/h; none in statics); compiled
        (rom_coupling_kernel.arm_loads), (4, r) and (4, r, r)."""
        w, al = np.asarray(motion.angular_velocity, float), np.asarray(motion.angular_acceleration, float)
        b = np.asarray(motion.gravity, float) - np.asarray(motion.linear_acceleration, float)
        ops = self.ops
        coriolis = h is not None and bool(np.any(w))
        return ck.arm_loads(
            w, al, b, self.rotations, self.offsets, ops.B, ops.flat_e, ops.flat_C, self.a,
            1.0 if h is None else float(h), coriolis,
        )  # fmt: skip

    def _arm_loads_reference(self, motion: HubMotion, h: float | None):
        """_arm_loads in NumPy (lists of c_k, F_k): the reference of the compiled kernel."""
        w, al = np.asarray(motion.angular_velocity, float), np.asarray(motion.angular_acceleration, float)
        b = np.asarray(motion.gravity, float) - np.asarray(motion.linear_acceleration, float)
        ops = self.ops
        cs, Fs = [], []
        for k in range(4):
            R, o = self.rotations[k], self.offsets[k]
            wk, ak = R.T @ w, R.T @ al
            bu = R.T @ (b - cross(al, o) - cross(w, cross(w, o)))
            Wk = hat(wk)
            A = -hat(ak) - Wk @ Wk
            c = ops.B @ bu + A.ravel() @ ops.flat_e
            F = ops.field_matrix(A)
            if h is not None and np.any(w):
                Cw = ops.field_matrix(Wk)
                F = F - (2.0 / h) * Cw
                c = c + (2.0 / h) * Cw @ self.a[k]
            cs.append(c)
            Fs.append(F)
        return cs, Fs

    def _residual(self, a, cs, Fs, thrusts, torques, pressures, inert, rhs_const):
        """(stacked residual (4r,), internal + inertia energy, stacked external load (4r,)), or
        None where an element inverts."""
        r = self.r
        res = np.empty(4 * r)
        ext = np.empty(4 * r)
        energy = 0.0
        tips = self.ops.tip_loads(a, thrusts, torques)
        for k in range(4):
            E, g, _ = self.model.potential(a[k], 1, pressures[k])
            if not np.isfinite(E):
                return None
            ext[k * r : (k + 1) * r] = cs[k] + Fs[k] @ a[k] + tips[k]
            res[k * r : (k + 1) * r] = g
            energy += E
        if inert is not None:
            d = a.ravel() - rhs_const
            Id = inert @ d
            res += Id
            energy += 0.5 * float(d @ Id)
        return res - ext, energy, ext

    def _refresh(self, a, thrusts, torques, pressures, shift) -> None:
        """The kept slow part of the Newton matrix at a: tangent minus the rotor-load Jacobian.
        A pressure stiffness that makes the tangent (plus the step's mass shift) indefinite is
        replaced by its PSD part, as RomArmPlant does (the solution does not change)."""
        slow = np.empty((4, self.r, self.r))
        for k in range(4):
            H_el, H_p = self.model.tangent_parts(a[k], pressures[k])
            H = H_el
            if H_p is not None:
                try:
                    np.linalg.cholesky(H_el + H_p + shift)
                    H = H_el + H_p
                except np.linalg.LinAlgError:
                    lam, Q = np.linalg.eigh(H_p)
                    H = H_el + (Q * np.maximum(lam, 0.0)) @ Q.T
            _, J = self.ops.tip_load(a[k], thrusts[k], torques[k], jacobian=True)
            slow[k] = H - J
        self._slow = slow
        self.refreshes += 1

    # ------------------------------------------------------------------ the solve
    def _prepare(self, motion, thrusts, torques, pressures, h: float | None):
        """What a solve needs besides the iterate: (cs, Fs, inert | None, rhs_const | None, start
        a, the step's mass shift for the refresh)."""
        cs, Fs = self._arm_loads(motion, h)
        inert = rhs_const = None
        shift = 0.0
        if h is not None:
            Mr = self.ops.reduced_mass / h**2
            shift = Mr
            if self.hub is not None:
                # blockdiag(M_r) / h^2 - U K^-1 U^T / h^2, U the stacked rigid rows (4r, 6)
                rows = self._rigid_rows_all(self.a)  # (4, 6, r)
                inert_a = self.inertia()
                K = vk.locked_inertia(
                    self._hub_spatial, float(inert_a.mass), inert_a.first_moment, inert_a.second_moment
                )
                inert = ck.coupling_matrix(self.ops.reduced_mass, float(h), rows, K)
                self._coupling = (rows, K)
            else:
                inert = np.kron(np.eye(4), Mr)
            rhs_const = (self.a + h * self.v).ravel()
            a = self.a + h * self.v
        else:
            a = self.a.copy()
        return cs, Fs, inert, rhs_const, a, shift

    def _kernel_arguments(self, pressures: np.ndarray) -> tuple[tuple, tuple]:
        """(pot, tip) of rom_newton_kernel.residual: the potential's arrays with the four arms'
        wall scales stacked (ReducedModel.kernel_arguments' -p_c xi_t per arm), and the tip
        face's operators; the constant arrays are gathered once."""
        if self._kernel_constant is None:
            ops = self.ops
            pot = self.model.kernel_arguments(np.zeros(pressures.shape[1]))
            pairs = np.ascontiguousarray(ops.pairs_local, np.int64)
            tip = (ops.xt0, ops.Vt, pairs, np.ascontiguousarray(ops.load_local, np.int64))
            self._kernel_constant = (pot[:-2], pot[-1], tip)
        head, rest, tip = self._kernel_constant
        walls = self.model._walls
        if walls is None:
            scales = np.zeros((len(pressures), 0))
        else:
            _, xi, cav, _, _ = walls
            scales = np.ascontiguousarray(-np.asarray(pressures, float)[:, cav] * xi)
        return (*head, scales, rest), tip

    def _solve(self, motion, thrusts, torques, pressures, h: float | None):
        """Static (h None) or one implicit Euler step of size h, all four arms; returns a1. The
        loop of _solve_reference, compiled (softquad.quad.rom_newton_kernel)."""
        thrusts, torques = np.asarray(thrusts, float), np.asarray(torques, float)
        pressures = np.asarray(pressures, float).reshape(4, 4)
        cs, Fs, inert, rhs_const, a, shift = self._prepare(motion, thrusts, torques, pressures, h)
        if self._slow is None:
            self._refresh(a, thrusts, torques, pressures, shift)
        pot, tip = self._kernel_arguments(pressures)
        has_inert = inert is not None
        inert_a = inert if inert is not None else np.zeros((1, 1))
        rhs = rhs_const if rhs_const is not None else np.zeros(1)
        cs_a, Fs_a = np.ascontiguousarray(cs), np.ascontiguousarray(Fs)
        tol, fresh, passes = -1.0, False, self.max_iterations
        while True:
            assert self._slow is not None
            status, a, tol, rn, fresh, used, its = kern.newton_loop(
                np.ascontiguousarray(a), self._slow, cs_a, Fs_a, thrusts, torques, inert_a, has_inert, rhs,
                pot, tip, self.rtol, tol, self._length_scale, self.contraction, passes, fresh,
            )  # fmt: skip
            self.iterations += int(its)
            passes -= int(used)
            if status == kern.REFRESH:
                self._refresh(a, thrusts, torques, pressures, shift)
                continue
            break
        if status == kern.START_INVERTED:
            raise ConvergenceError("ROM arms: an element of the start shape is inverted")
        if status == kern.CONVERGED or (status == kern.EXHAUSTED and rn <= tol):
            return a
        raise ConvergenceError(
            f"ROM arms: Newton did not converge at t = {self.time:.6g} s (|R| = {rn:.3e}, tolerance "
            f"{tol:.3e}); try a smaller step (--arm-rate) or the FEM arms"
        )

    def _solve_reference(self, motion, thrusts, torques, pressures, h: float | None):
        """_solve in Python and NumPy: the reference the compiled loop is tested against."""
        r = self.r
        thrusts, torques = np.asarray(thrusts, float), np.asarray(torques, float)
        pressures = np.asarray(pressures, float).reshape(4, 4)
        cs, Fs, inert, rhs_const, a, shift = self._prepare(motion, thrusts, torques, pressures, h)
        if self._slow is None:
            self._refresh(a, thrusts, torques, pressures, shift)

        def matrix():
            assert self._slow is not None
            J = np.zeros((4 * r, 4 * r))
            for k in range(4):
                J[k * r : (k + 1) * r, k * r : (k + 1) * r] = self._slow[k] - Fs[k]
            return J if inert is None else J + inert

        out = self._residual(a, cs, Fs, thrusts, torques, pressures, inert, rhs_const)
        if out is None:
            raise ConvergenceError("ROM arms: an element of the start shape is inverted")
        res, energy, ext = out
        scale = sum(np.linalg.norm(c) for c in cs) + float(np.linalg.norm(thrusts)) + np.linalg.norm(res)
        tol = max(self.rtol * float(scale), 1e-14)
        lu = sla.lu_factor(matrix())
        fresh = False
        rn = float(np.linalg.norm(res))
        for _ in range(self.max_iterations):
            if rn <= tol:
                return a
            self.iterations += 1
            d = -sla.lu_solve(lu, res).reshape(4, r)
            if float(np.abs(d).max()) <= 1e-12 * self._length_scale:  # at round-off
                return a + d
            trial, out = self._line_search(
                a, d, res, energy, ext, rn, (cs, Fs, thrusts, torques, pressures, inert, rhs_const)
            )
            if out is None:
                if fresh:
                    break
                self._refresh(a, thrusts, torques, pressures, shift)
                lu, fresh = sla.lu_factor(matrix()), True
                continue
            a, (res, energy, ext) = trial, out
            rn_new = float(np.linalg.norm(res))
            if rn_new > self.contraction * rn and rn_new > tol:  # slow contraction: refresh
                self._refresh(a, thrusts, torques, pressures, shift)
                lu, fresh = sla.lu_factor(matrix()), True
            else:
                fresh = False
            rn = rn_new
        if rn <= tol:
            return a
        raise ConvergenceError(
            f"ROM arms: Newton did not converge at t = {self.time:.6g} s (|R| = {rn:.3e}, tolerance "
            f"{tol:.3e}); try a smaller step (--arm-rate) or the FEM arms"
        )

    def _line_search(self, a, d, res, energy, ext, rn, args):
        """Backtracking along d on the frozen-load energy (the loads held at a, as the full
        solver treats follower loads, softquad.solvers.newton): Pi(a') + inertia - f(a) . a'.
        Near the minimum, where the predicted decrease is below the energy's round-off, and
        where d is no descent direction of it, a smaller |R| is the test instead."""
        slope = float(res @ d.ravel())
        base = energy - float(ext @ a.ravel())
        step = 1.0
        for _ in range(20):
            trial = a + step * d
            out = self._residual(trial, *args)
            if out is not None:
                e_t = out[1] - float(ext @ trial.ravel())
                smaller = float(np.linalg.norm(out[0])) < rn
                if slope < 0 and e_t <= base + 1e-4 * step * slope:
                    return trial, out
                if (slope >= 0 or -slope <= 1e-13 * abs(base)) and smaller:
                    return trial, out
            step *= 0.5
        return a, None
