"""softquad: finite-element simulation and control of pneumatic soft robots (PMSQ)."""

__version__ = "0.1.0"
