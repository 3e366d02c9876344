"""The reduced-order arm behind the Plant protocol: RomArmPlant.

One reduced model (softquad.reduced) of the single arm drives every arm of an ArmScene: the
arms are separate bodies, identical in their own frames (arm.scene), so arm k's state is its own
reduced coordinates a_k (r,) and velocities v_k. A step is, for each arm, one converged implicit
Euler step (or a static solve) with Newton on r unknowns (softquad.reduced.newton), under
  - its four cavity pressures (Pa), and
  - the uniform body acceleration g - R_k^T a_hub, where a_hub = Control.frame.linear_acceleration
    is the hub's acceleration in the model (hub) frame and R_k the arm's yaw placement.
Outputs are the FemArmPlant's Observation: tips and tip frames in each arm's frame (tip rows
and reconstructed tip-face nodes), cavity volumes (reconstructed wall nodes). The full mesh is
reconstructed only when asked (`state`, `positions`: VTU output). A failed step raises
ConvergenceError and leaves the state unchanged, as FemPlant does.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from softquad.arm.scene import ArmScene, build_arm_scene
from softquad.errors import ConvergenceError, SceneError
from softquad.integrators import ExitStatus, StepReport
from softquad.model.observation import Observation
from softquad.model.state import State
from softquad.plants.base import as_control
from softquad.reduced import fast_arms, fast_step
from softquad.reduced.dense import _cholesky
from softquad.reduced.model_file import ReducedModelFile, load_reduced_model
from softquad.reduced.newton import (
    ReducedNewtonOptions,
    TangentCache,
    implicit_euler_step,
    rayleigh_damping,
    solve_static,
)
from softquad.reduced.online import ReducedModel
from softquad.reduced.system_hash import system_model_hash
from softquad.system.system import System

__all__ = ["DEFAULT_NEWTON", "RomArmPlant", "single_arm_scene"]

#: Chord iterations with BFGS updates (the reduced tangent is kept, and updated after every
#: step, while |g| contracts 2x per iteration; softquad.reduced.newton) to a
#: relative force residual of 1e-5: the hyper-reduction error is ~1e-3, so a tighter solve buys
#: no accuracy, and each decade costs about one more iteration (docs/reduced.md).
DEFAULT_NEWTON = ReducedNewtonOptions(rtol=1e-5, reuse_tangent=True, contraction=0.5, bfgs_update=True)


def single_arm_scene(scene: ArmScene) -> ArmScene:
    """The one-arm scene with the same mesh, materials, gravity and damping as `scene`."""
    if scene.n_arms == 1:
        return scene
    m = scene.meshes
    return build_arm_scene(
        geometry=m.geometry,
        level=m.level,
        materials=scene.materials,
        n_arms=1,
        conforming=m.conforming,
        order=m.order,
        gravity=scene.model.gravity,
        rayleigh_mass=scene.model.rayleigh_mass,
        rayleigh_stiffness=scene.model.rayleigh_stiffness,
    )


class RomArmPlant:
    """Reduced-order PMSQ arm(s). integrator: "implicit_euler" (default) or "static" (every
    step is an equilibrium under the step's inputs)."""

    def __init__(
        self,
        scene: ArmScene,
        rom: str | os.PathLike | ReducedModelFile,
        integrator: str = "implicit_euler",
        newton: ReducedNewtonOptions | None = None,
        arm_system: System | None = None,
    ):
        if integrator not in ("implicit_euler", "static"):
            raise SceneError(
                f"RomArmPlant integrator must be 'implicit_euler' or 'static', got {integrator!r}"
            )
        self.scene = scene
        self.integrator = integrator
        self.arm_system = arm_system or System(single_arm_scene(scene).model)
        if isinstance(rom, ReducedModelFile):
            rom_file = rom
            from softquad.reduced.fingerprint import check_model_hash

            check_model_hash(rom.model_hash, system_model_hash(self.arm_system))
        else:
            rom_file = load_reduced_model(Path(rom), expected_hash=system_model_hash(self.arm_system))
        self.model = ReducedModel(self.arm_system, rom_file, check_hash=False)
        self.rom = rom_file
        self.newton = newton or DEFAULT_NEWTON
        self.r = self.model.r
        self._rotations = np.array([pl.rotation() for pl in scene.placements])
        self._tip_rest = np.broadcast_to(np.asarray(scene.meshes.tip_point, float), (self.n_arms, 3)).copy()
        ls = self.arm_system.length_scale
        self._length_scale = float(np.sqrt(self.arm_system.total_mass()) * ls)
        self._caches = [TangentCache() for _ in range(self.n_arms)]
        self._full_system: System | None = self.arm_system if scene.n_arms == 1 else None
        self.last_report: StepReport | None = None
        #: Implicit Euler steps by the compiled Newton loop (softquad.reduced.fast_step), the same
        #: algorithm as softquad.reduced.newton.implicit_euler_step with this plant's potential
        #: (False: that Python reference).
        self.compiled_newton = True
        self.reset()

    # ------------------------------------------------------------------ protocol
    @property
    def n_arms(self) -> int:
        return self.scene.n_arms

    @property
    def cavities_per_arm(self) -> int:
        return self.arm_system.n_cavities

    @property
    def n_inputs(self) -> int:
        return self.n_arms * self.cavities_per_arm

    @property
    def n_outputs(self) -> int:
        return Observation.size(self.n_arms, self.n_inputs)

    def reset(self, state: State | None = None, pressures=None) -> Observation:
        """Back to `state` (a full State of the scene, projected onto the basis), or rest."""
        if state is None:
            self.a = np.zeros((self.n_arms, self.r))
            self.v = np.zeros((self.n_arms, self.r))
            self.time = 0.0
        else:
            self.a, self.v = self.reduced_from_state(state)
            self.time = float(state.time)
        self.pressures = np.zeros(self.n_inputs) if pressures is None else self.tiled(pressures)
        self.last_report = None
        for c in self._caches:
            c.factor, c.key = None, None
        return self.observation

    def reset_reduced(self, a: np.ndarray, v: np.ndarray | None = None, time_s: float = 0.0, pressures=None):
        """Back to reduced coordinates a (n_arms, r) (velocities v, default zero)."""
        self.a = np.array(a, float).reshape(self.n_arms, self.r)
        self.v = np.zeros_like(self.a) if v is None else np.array(v, float).reshape(self.n_arms, self.r)
        self.time = float(time_s)
        self.pressures = np.zeros(self.n_inputs) if pressures is None else self.tiled(pressures)
        self.last_report = None
        for c in self._caches:
            c.factor, c.key = None, None
        return self.observation

    def step(self, control, dt: float) -> Observation:
        control = as_control(control, self.n_inputs)
        p = self.arm_system.check_pressures(control.cavity_pressures[: self.cavities_per_arm])
        p_all = np.asarray(control.cavity_pressures, float).reshape(self.n_arms, -1)
        if p_all.shape[1] != self.cavities_per_arm or not np.all(np.isfinite(p_all)):
            raise SceneError(f"expected {self.n_inputs} finite cavity pressures (Pa), got {p_all.size}")
        del p
        hub = np.zeros(3) if control.frame is None else np.asarray(control.frame.linear_acceleration, float)
        if control.frame is not None and control.frame.rotating:
            raise SceneError(
                "the reduced arm takes the hub's linear acceleration only; rotating-frame loads "
                "(angular velocity / acceleration) need the full FEM plant"
            )
        t0 = time.perf_counter()
        a1 = np.empty_like(self.a)
        v1 = np.empty_like(self.v)
        iters = 0
        worst = 0.0
        tol = 0.0
        for k, (a1[k], v1[k], rep) in enumerate(self._solve_arms(p_all, hub, dt)):
            iters += rep.iterations
            worst, tol = max(worst, rep.residual), max(tol, rep.tolerance)
            if not rep.converged:
                self.last_report = StepReport(
                    ExitStatus[rep.status.name],
                    iters,
                    rep.residual,
                    rep.tolerance,
                    time.perf_counter() - t0,
                    message=rep.message,
                )
                raise ConvergenceError(
                    f"reduced arm {k + 1} at t = {self.time:.6g} s (dt = {dt:g} s): {rep.message}",
                    report=self.last_report,
                )
        self.a, self.v = a1, v1
        self.time += float(dt)
        self.pressures = p_all.ravel().copy()
        self.last_report = StepReport(ExitStatus.CONVERGED, iters, worst, tol, time.perf_counter() - t0)
        return self.observation

    def _solve_arms(self, p_all: np.ndarray, hub: np.ndarray, dt: float):
        """(a1, v1, report) of every arm in order, up to the first failure: arm by arm, or all
        in one compiled call (softquad.reduced.fast_arms) for several undamped arms."""
        model = self.model
        accs = [model.gravity - self._rotations[k].T @ hub for k in range(self.n_arms)]
        batched = self.compiled_newton and self.integrator == "implicit_euler" and self.n_arms > 1
        if not (batched and model.rayleigh == (0.0, 0.0)):
            for k in range(self.n_arms):
                yield self._solve(k, p_all[k], accs[k], dt)
            return
        f = np.array([model.external_force(acc) for acc in accs])
        scales = [
            float(np.linalg.norm(f[k]) + np.linalg.norm(model.pressure_load(self.a[k], p_all[k])))
            + float(np.linalg.norm(model.reduced_mass @ self.v[k])) / dt
            for k in range(self.n_arms)
        ]
        yield from fast_arms.compiled_implicit_euler_steps(
            model,
            self.a,
            self.v,
            dt,
            p_all,
            f,
            np.array(scales),
            self.newton,
            self._caches,
            self._length_scale,
        )

    def _solve(self, k: int, pressures: np.ndarray, acceleration: np.ndarray, dt: float):
        model = self.model
        f = model.external_force(acceleration)

        shift = 0.0 if self.integrator == "static" else model.reduced_mass / dt**2
        potential = self._potential(pressures, shift)
        a0 = self.a[k]
        scale = float(np.linalg.norm(f) + np.linalg.norm(model.pressure_load(a0, pressures)))
        if self.integrator == "static":
            a1, rep = solve_static(potential, a0, f, scale, self.newton, self._caches[k], self._length_scale)
            return a1, np.zeros_like(a1), rep
        alpha, beta = model.rayleigh
        K = model.elastic_tangent(a0) if beta else None
        C = rayleigh_damping(model.reduced_mass, K, alpha, beta)
        scale += float(np.linalg.norm(model.reduced_mass @ self.v[k])) / dt
        if self.compiled_newton:
            return fast_step.compiled_implicit_euler_step(
                model,
                a0,
                self.v[k],
                dt,
                pressures,
                f,
                C,
                scale,
                self.newton,
                self._caches[k],
                self._length_scale,
            )
        return implicit_euler_step(
            potential,
            a0,
            self.v[k],
            dt,
            model.reduced_mass,
            f,
            C,
            scale,
            self.newton,
            self._caches[k],
            self._length_scale,
        )

    def _potential(self, pressures: np.ndarray, shift):
        """The reduced potential for Newton. Its Newton matrix is the exact tangent where that
        (plus the step's mass term `shift`) is positive definite, else the elastic tangent plus
        the PSD part of the pressure stiffness, which is indefinite when the cavity walls are
        about to balloon (cf. the full solver's "projected_no_pressure" fallback); the
        minimiser does not change, only the path to it."""
        model = self.model

        def potential(a, order):
            E, g, _ = model.potential(a, min(order, 1), pressures)
            if order < 2 or not np.isfinite(E):
                return E, g, None
            H_el, H_p = model.tangent_parts(a, pressures)
            if H_p is None:
                return E, g, H_el
            H = H_el + H_p
            if not _cholesky(np.ascontiguousarray(H + shift))[1]:
                # Keep the stiffening part of the pressure stiffness (its PSD projection): with
                # the whole of it dropped, directions it stiffens are overshot and the chord
                # iteration needs a fresh tangent about every other step.
                lam, Q = np.linalg.eigh(H_p)
                return E, g, H_el + (Q * np.maximum(lam, 0.0)) @ Q.T
            return E, g, H

        return potential

    @property
    def observation(self) -> Observation:
        outs = [self.model.outputs(a) for a in self.a]
        tips = np.array([o[0][0] for o in outs])
        rots = np.array([o[1][0] for o in outs])
        vols = np.concatenate([o[2] for o in outs])
        return Observation(self.time, self._tip_rest + tips, self._tip_rest, rots, vols, self.pressures)

    def save_state(self) -> dict:
        """Reduced state and the chord iteration's Newton matrices (so that a restored run
        takes exactly the same Newton path: branches from one saved state are identical)."""
        r = self.r
        tangents = np.full((self.n_arms, r, r), np.nan)
        keys = np.full(self.n_arms, np.nan)
        for k, c in enumerate(self._caches):
            if c.factor is not None and isinstance(c.key, tuple) and c.key[0] == "implicit_euler":
                tangents[k], keys[k] = c.factor.matrix, float(c.key[1])
        return {
            "a": self.a.copy(),
            "v": self.v.copy(),
            "time": float(self.time),
            "pressures": self.pressures.copy(),
            "tangents": tangents,
            "tangent_dt": keys,
        }

    def restore_state(self, saved: dict) -> None:
        from softquad.reduced.dense import DenseSpdFactor

        self.a = np.array(saved["a"], float).reshape(self.n_arms, self.r)
        self.v = np.array(saved["v"], float).reshape(self.n_arms, self.r)
        self.time = float(saved["time"])
        self.pressures = np.array(saved["pressures"], float)
        self.last_report = None
        tangents = saved.get("tangents")
        for k, c in enumerate(self._caches):
            c.factor, c.key = None, None
            if tangents is not None and np.isfinite(saved["tangent_dt"][k]):
                H = np.array(tangents[k], float)
                c.put(
                    DenseSpdFactor(H, self.newton.eigenvalue_floor),
                    ("implicit_euler", float(saved["tangent_dt"][k])),
                )

    # ------------------------------------------------------------------ outputs
    def tiled(self, pressures) -> np.ndarray:
        """One arm's cavity pressures on every arm (as FemArmPlant.tiled)."""
        p = np.asarray(pressures, float).reshape(-1)
        return np.tile(p, self.n_arms) if p.size == self.cavities_per_arm else p

    def tip_displacements(self, state: State | None = None) -> np.ndarray:
        """(n_arms, 3) tip displacements in each arm's frame, m (of `state` if given)."""
        a = self.a if state is None else self.reduced_from_state(state)[0]
        return np.array([self.model.tip_displacements(x)[0] for x in a])

    def tip_velocities(self) -> np.ndarray:
        """(n_arms, 3) tip velocities in each arm's frame, m/s."""
        return np.array([self.model.tip_velocities(v)[0] for v in self.v])

    def cavity_volumes(self, state: State | None = None) -> np.ndarray:
        """(n_arms, cavities per arm) cavity volumes, m^3."""
        a = self.a if state is None else self.reduced_from_state(state)[0]
        return np.array([self.model.cavity_volumes(x) for x in a])

    def equilibrium_reduced(self, pressures=None, a0: np.ndarray | None = None, load_steps: int = 1):
        """(n_arms, r) static equilibrium under the pressures (one arm's four, or all), with
        gravity, ramped over load_steps; raises ConvergenceError. The state is not changed."""
        p_all = np.zeros(self.n_inputs) if pressures is None else self.tiled(pressures)
        p_all = p_all.reshape(self.n_arms, -1)
        a = (
            np.zeros((self.n_arms, self.r))
            if a0 is None
            else np.array(a0, float).reshape(self.n_arms, self.r)
        )
        for k in range(self.n_arms):
            for s in np.arange(1, load_steps + 1) / load_steps:
                p = s * p_all[k]
                f = self.model.external_force(s * self.model.gravity)
                potential = self._potential(p, 0.0)

                scale = float(np.linalg.norm(f) + np.linalg.norm(self.model.pressure_load(a[k], p)))
                a[k], rep = solve_static(potential, a[k], f, scale, self.newton, None, self._length_scale)
                if not rep.converged:
                    raise ConvergenceError(f"reduced static equilibrium of arm {k + 1}: {rep.message}")
        return a

    def equilibrium(self, pressures=None, initial: State | None = None, load_steps: int = 1) -> State:
        """FemArmPlant.equilibrium on the reduced model; returns the reconstructed full State."""
        a0 = None if initial is None else self.reduced_from_state(initial)[0]
        a = self.equilibrium_reduced(pressures, a0, load_steps)
        return self.state_from_reduced(a, np.zeros_like(a), 0.0 if initial is None else initial.time)

    # ------------------------------------------------------------------ full-state conversion
    @property
    def system(self) -> System:
        """The full System of the scene (built on first use for four arms: VTU output)."""
        if self._full_system is None:
            self._full_system = System(self.scene.model)
        return self._full_system

    def positions(self) -> np.ndarray:
        """Reconstructed nodal positions of the whole scene (n, 3), m (mesh output)."""
        return self._place([self.model.positions(a) for a in self.a])

    @property
    def state(self) -> State:
        """The reconstructed full State (positions and velocities of every node)."""
        return self.state_from_reduced(self.a, self.v, self.time)

    def state_from_reduced(self, a: np.ndarray, v: np.ndarray, time_s: float) -> State:
        V = self.model
        x = self._place([V.positions(ak) for ak in a])
        vel = self._place([V.velocities(vk) for vk in v], rotate_only=True)
        return State(x, vel, float(time_s))

    def reduced_from_state(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """Per-arm M-orthogonal projections (a, v) (n_arms, r) of a full State of the scene."""
        n = self.arm_system.n_nodes
        x = np.asarray(state.positions, float)
        u = np.asarray(state.velocities, float)
        if x.shape != (self.n_arms * n, 3):
            raise SceneError(
                f"a state of this scene has {self.n_arms * n} nodes, got {x.shape[0]}; "
                "was it computed on another mesh?"
            )
        a = np.empty((self.n_arms, self.r))
        v = np.empty((self.n_arms, self.r))
        for k, pl in enumerate(self.scene.placements):
            R = self._rotations[k]
            off = np.zeros(3) if pl.offset_m is None else np.asarray(pl.offset_m, float)
            xk = (x[k * n : (k + 1) * n] - off) @ R
            vk = u[k * n : (k + 1) * n] @ R
            a[k] = self.model.project(xk)
            v[k] = self.model.project_velocity(vk)
        return a, v

    def _place(self, per_arm: list[np.ndarray], rotate_only: bool = False) -> np.ndarray:
        out = []
        for k, pl in enumerate(self.scene.placements):
            if rotate_only:
                out.append(per_arm[k] @ self._rotations[k].T)
            else:
                out.append(pl.apply(per_arm[k]))
        return np.vstack(out)
