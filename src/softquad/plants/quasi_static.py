"""A quasi-static arm: the FEM advanced every `update_every` steps, a first-order tip
prediction in between.

The paper's PI controller ramps a cavity by ~0.1-1 kPa per second, hundreds of times slower
than the arm's dynamics, so the arm is in equilibrium at every control step. Between FEM steps
this plant predicts the tip to first order from the last FEM state,
    p(P) = p_FEM + J (P - P_FEM),   J = d tip / d P  (softquad.solvers.sensitivity),
and every `update_every`-th step advances the FEM (implicit Euler over the accumulated time)
under the latest pressures, which corrects it. With update_every = 1 it is the FEM plant
(stepped at every control step, with no sensitivity computed).
Past a limit point (no positive definite static Hessian) J is unavailable and the prediction
holds the last FEM tip (zero-order hold).
"""

from __future__ import annotations

import numpy as np

from softquad.integrators import StepReport
from softquad.model.observation import Observation
from softquad.plants.base import as_control
from softquad.plants.fem import FemArmPlant

__all__ = ["QuasiStaticArmPlant"]


class QuasiStaticArmPlant:
    def __init__(self, fem: FemArmPlant, update_every: int, predictor: bool = True):
        if update_every < 1:
            raise ValueError(f"update_every must be >= 1, got {update_every}")
        self.fem = fem
        self.update_every = int(update_every)
        self.predictor = predictor
        self.last_report: StepReport | None = None
        self._since = 0
        self._time = fem.state.time
        self._refresh()

    # ------------------------------------------------------------------ protocol
    @property
    def n_inputs(self) -> int:
        return self.fem.n_inputs

    @property
    def n_outputs(self) -> int:
        return self.fem.n_outputs

    def reset(self) -> Observation:
        self.fem.reset()
        self._since, self._time = 0, self.fem.state.time
        self._refresh()
        return self.observation

    def step(self, control, dt: float) -> Observation:
        control = as_control(control, self.n_inputs)
        self._pressures = control.cavity_pressures.copy()
        self._since += 1
        self._time += dt
        if self._since == self.update_every:
            self.fem.step(control, self.update_every * dt)
            self.last_report = self.fem.last_report
            self._since = 0
            self._refresh()
        return self.observation

    @property
    def observation(self) -> Observation:
        tips = self._tips_fem
        if self._J is not None:
            tips = tips + np.einsum(
                "kic,kc->ki", self._J, (self._pressures - self._p_fem).reshape(tips.shape[0], -1)
            )
        o = self._obs_fem
        return Observation(
            self._time, tips, o.tip_rest_positions_m, o.tip_rotations, o.cavity_volumes_m3, self._pressures
        )

    def save_state(self) -> dict:
        s = self.fem.save_state()
        s.update(since=self._since, qs_time=self._time, qs_pressures=self._pressures.copy())
        return s

    def restart_point(self) -> None:
        """A checkpoint was written (FemPlant.restart_point)."""
        self.fem.restart_point()

    def restore_state(self, saved: dict) -> None:
        self.fem.restore_state(saved)
        self._refresh()
        self._since = int(saved["since"])
        self._time = float(saved["qs_time"])
        self._pressures = np.array(saved["qs_pressures"], float)

    # ------------------------------------------------------------------ internals
    def _refresh(self) -> None:
        """Re-linearise at the FEM state: its tips, pressures and the tip sensitivity."""
        fem = self.fem
        self._obs_fem = fem.observation
        self._tips_fem = self._obs_fem.tip_positions_m
        self._p_fem = fem.pressures.copy()
        self._pressures = self._p_fem.copy()
        # With update_every = 1 every step is a FEM step: nothing is predicted, so the
        # sensitivity (a static Hessian factorisation per step) is not computed.
        self._J = self.tip_sensitivity() if self.predictor and self.update_every > 1 else None

    def tip_sensitivity(self) -> np.ndarray | None:
        """(n_arms, 3, cavities per arm) d tip / d P at the last FEM state, m/Pa."""
        return self.fem.tip_pressure_sensitivity()
