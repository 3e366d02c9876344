"""A run's saved states (the gravity equilibrium of reproduce and of its PI reference)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from softquad.files import atomic_path
from softquad.model.state import State

__all__ = ["load_state", "save_state"]


def save_state(path: Path, state: State) -> None:
    """The gravity equilibrium of a run (positions, velocities, time), atomically."""
    with atomic_path(path) as tmp:
        np.savez(tmp, positions=state.positions, velocities=state.velocities, time=state.time)


def load_state(path: Path) -> State:
    with np.load(path, allow_pickle=False) as d:
        return State(d["positions"].copy(), d["velocities"].copy(), float(d["time"]))
