"""The controller protocol and the observation a controller receives.

Frame (the arm frame): the arm points along +x from the hub to the tip, y is horizontal, z is up.
All quantities are SI: seconds, metres, pascals. A controller maps (t, observation) to the four
cavity pressures [P1, P2, P3, P4] in Pa; it never touches a solver, so the same controller drives
a FEM simulation, a reduced model, or a real arm.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from softquad.errors import SoftquadError

__all__ = ["ControlError", "Controller", "Observation", "N_CAVITIES"]

N_CAVITIES = 4


class ControlError(SoftquadError, ValueError):
    """A controller parameter, state or observation is invalid."""


def _vector(value, n: int, name: str, owner: str = "Observation") -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ControlError(f"{owner}: {name} must be a sequence of {n} numbers, got {value!r}.") from None
    if a.shape != (n,):
        raise ControlError(
            f"{owner}: {name} must have shape ({n},), got shape {a.shape}; pass one value per "
            f"{'axis (x, y, z) in metres' if n == 3 else 'cavity [P1, P2, P3, P4] in Pa'}."
        )
    if not np.all(np.isfinite(a)):
        raise ControlError(f"{owner}: {name} contains NaN or inf: {a}.")
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Observation:
    """What a controller sees at one control instant (SI units, arm frame).

    - ``time_s``: simulation time, s.
    - ``tip_position_m``: current tip position (3,), m.
    - ``tip_rest_position_m``: tip position of the undeformed arm (3,), m; targets are relative
      to it.
    - ``cavity_pressures_pa``: the pressures currently applied [P1..P4] in Pa, or ``None``.

    Arrays are copied and made read-only.
    """

    time_s: float
    tip_position_m: np.ndarray
    tip_rest_position_m: np.ndarray
    cavity_pressures_pa: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = float(self.time_s)
        if not math.isfinite(t):
            raise ControlError(f"Observation: time_s must be finite, got {self.time_s!r}.")
        object.__setattr__(self, "time_s", t)
        object.__setattr__(self, "tip_position_m", _vector(self.tip_position_m, 3, "tip_position_m"))
        object.__setattr__(
            self, "tip_rest_position_m", _vector(self.tip_rest_position_m, 3, "tip_rest_position_m")
        )
        if self.cavity_pressures_pa is not None:
            object.__setattr__(
                self,
                "cavity_pressures_pa",
                _vector(self.cavity_pressures_pa, N_CAVITIES, "cavity_pressures_pa"),
            )

    @property
    def tip_displacement_m(self) -> np.ndarray:
        """Tip position relative to the undeformed tip, m."""
        return self.tip_position_m - self.tip_rest_position_m


@runtime_checkable
class Controller(Protocol):
    """Anything that maps (t, observation) to four cavity pressures in Pa."""

    def reset(self) -> None:
        """Return to the initial state."""
        ...

    def __call__(self, t: float, observation: Observation) -> np.ndarray:
        """Pressures [P1, P2, P3, P4] in Pa to apply from time t on."""
        ...
