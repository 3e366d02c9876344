"""State (positions, velocities, time) and Control (inputs): plain arrays, cheap to copy."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class State:
    """Mechanical state of all nodes (all bodies concatenated), SI units."""

    positions: np.ndarray  # (n, 3) m
    velocities: np.ndarray  # (n, 3) m/s
    time: float = 0.0

    def copy(self) -> State:
        return State(self.positions.copy(), self.velocities.copy(), self.time)


@dataclass(frozen=True)
class Control:
    """Inputs applied during a step: cavity pressures (Pa, in Model.cavities order) and a
    load factor that scales gravity, point loads and prescribed displacements (static ramps)."""

    cavity_pressures: np.ndarray = field(default_factory=lambda: np.zeros(0))
    load_factor: float = 1.0
