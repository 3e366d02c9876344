"""External loads that do not depend on the deformation: body forces and point loads.

Both are potentials linear in the displacement, E = -s f . (x - X), so their gradient is the
constant -s f and their Hessian zero. s is the static integrator's load-ramp factor.

Body force: the consistent load of a uniform acceleration field,
    f = M (g - a)  (tiled over nodes),
with g the model's gravity and a the linear acceleration of the model frame (Control.frame),
expressed in the model frame: what an arm rooted in an accelerating hub feels (d'Alembert).
The rotational frame loads (Euler, centrifugal, Coriolis) are a separate term.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from softquad.physics.term import Accumulator, TermInputs

__all__ = ["BodyForceTerm", "PointLoadTerm"]


@dataclass(frozen=True)
class BodyForceTerm:
    """Gravity (and the frame's linear acceleration) as the consistent nodal load M (g - a)."""

    mass_full: sp.csr_matrix  # (3n, 3n) consistent mass of all nodes incl. point masses, kg
    gravity: np.ndarray  # (3,) m/s^2, model frame
    rest_positions: np.ndarray  # (n, 3) m
    name: str = "body_force"
    conservative: bool = True
    # The last (acceleration, force) pair: on a fixed frame every evaluation of a run asks for
    # the same acceleration, and the mass mat-vec was about 10 % of a paper-size evaluation.
    _last: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def blocks(self) -> dict[str, np.ndarray]:
        return {}

    def acceleration(self, inputs: TermInputs) -> np.ndarray:
        """The uniform body acceleration s g - a (m/s^2) that loads every node."""
        a = inputs.load_scale * np.asarray(self.gravity, dtype=float)
        frame = inputs.control.frame
        if frame is not None:
            a = a - frame.linear_acceleration
        return a

    def force(self, acceleration: np.ndarray) -> np.ndarray:
        """Full nodal force vector (3n,) N of a uniform acceleration field (m/s^2)."""
        a = np.asarray(acceleration, dtype=float)
        last = self._last.get("pair")
        if last is not None and np.array_equal(last[0], a):
            return last[1]  # the same values bit for bit: the product is deterministic
        n = self.rest_positions.shape[0]
        f = self.mass_full @ np.tile(a, n)
        f.setflags(write=False)  # shared by later calls: nobody may change it in place
        self._last["pair"] = (a.copy(), f)
        return f

    def evaluate(self, inputs: TermInputs, order: int, mode: str, out: Accumulator) -> None:
        a = self.acceleration(inputs)
        if not np.any(a):
            return
        f = self.force(a)
        out.add_energy(-float(f @ (inputs.x - self.rest_positions).ravel()))
        if order >= 1:
            out.add_full_vector(-f)


@dataclass(frozen=True)
class PointLoadTerm:
    """Fixed forces (N) on nodes: the model's point loads, summed into one full vector."""

    force_full: np.ndarray  # (3n,) N
    rest_positions: np.ndarray  # (n, 3) m
    name: str = "point_loads"
    conservative: bool = True

    def blocks(self) -> dict[str, np.ndarray]:
        return {}

    def evaluate(self, inputs: TermInputs, order: int, mode: str, out: Accumulator) -> None:
        f = inputs.load_scale * self.force_full
        out.add_energy(-float(f @ (inputs.x - self.rest_positions).ravel()))
        if order >= 1:
            out.add_full_vector(-f)
