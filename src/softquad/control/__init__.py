"""softquad.control: controllers that map (t, observation) to four cavity pressures in Pa."""

from softquad.control.periodic import PeriodicController, periodic_pressures
from softquad.control.pi import (
    DEMAND_MATRIX,
    PIParams,
    PIPressureController,
    PIState,
    PIStepInfo,
    pi_step,
)
from softquad.control.protocol import N_CAVITIES, ControlError, Controller, Observation

__all__ = [
    "N_CAVITIES",
    "ControlError",
    "Controller",
    "Observation",
    "PeriodicController",
    "periodic_pressures",
    "DEMAND_MATRIX",
    "PIParams",
    "PIState",
    "PIStepInfo",
    "pi_step",
    "PIPressureController",
]
