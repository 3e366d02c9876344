"""The validated scene as frozen dataclasses (what softquad.scene.sections produces).

Units: coordinates (boxes, probe points) are in the unit of the body's mesh file; every other
number is SI (Pa, kg/m^3, m/s^2, s, N, kg, m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from softquad.units import LENGTH_UNITS

__all__ = [
    "DEFAULT_BODY",
    "BodySpec",
    "ControllerSpec",
    "FixedSpec",
    "GravitySpec",
    "MaterialSpec",
    "MeshSpec",
    "PointLoadSpec",
    "PointMassSpec",
    "PressureSpec",
    "ProbeSpec",
    "Scene",
    "Selection",
    "SolveSpec",
    "TieSpec",
    "VisualSpec",
]

#: The body of a scene that has a [mesh] and no [[body]] tables.
DEFAULT_BODY = "body"


@dataclass(frozen=True)
class MeshSpec:
    file: Path  # absolute
    unit: str = "m"
    element: str | None = None  # None: keep the file's element order

    @property
    def scale(self) -> float:
        """Metres per mesh unit."""
        return LENGTH_UNITS[self.unit]


@dataclass(frozen=True)
class BodySpec:
    """A body: the whole mesh file, or some of its regions (3D physical groups)."""

    key: str
    name: str
    mesh: MeshSpec
    regions: tuple[str, ...] | None = None  # None: every tet of the file


@dataclass(frozen=True)
class MaterialSpec:
    key: str  # "material[0]", for error messages
    body: str
    region: str
    law: str
    parameters: dict  # the law's canonical parameters by scene key (softquad.materials)
    density: float  # kg/m^3


@dataclass(frozen=True)
class Selection:
    """Nodes of a body chosen by a named group or by a box (box in the body's mesh unit)."""

    key: str
    body: str = DEFAULT_BODY
    group: str | None = None
    box: tuple[float, float, float, float, float, float] | None = None


@dataclass(frozen=True)
class FixedSpec(Selection):
    components: tuple[int, ...] = (0, 1, 2)
    displacement: tuple[float, float, float] | None = None  # m


@dataclass(frozen=True)
class TieSpec(Selection):
    """The selected nodes of `body` (the slave) follow the material points of `master`."""

    master: str = ""
    kind: str = "embedded"  # "embedded" | "coincident"
    tolerance: float = 1e-7  # m, coincident only


@dataclass(frozen=True)
class PointLoadSpec(Selection):
    force: tuple[float, float, float] = (0.0, 0.0, 0.0)  # N, total over the nodes


@dataclass(frozen=True)
class PointMassSpec(Selection):
    mass: float = 0.0  # kg, total over the nodes


@dataclass(frozen=True)
class GravitySpec:
    acceleration: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s^2


@dataclass(frozen=True)
class PressureSpec:
    """Pressure (Pa) in a closed surface of a body: constant, or piecewise linear in
    (pseudo-)time; neither when a [controller] sets it."""

    key: str
    surface: str
    body: str = DEFAULT_BODY
    pressure: float | None = None
    times: tuple[float, ...] | None = None
    values: tuple[float, ...] | None = None

    def at(self, t: float) -> float:
        """Pressure (Pa) at time t: piecewise linear, held constant outside [times]."""
        if self.pressure is not None:
            return self.pressure
        if self.times is None or self.values is None:
            return 0.0
        return float(np.interp(t, self.times, self.values))


@dataclass(frozen=True)
class SolveSpec:
    kind: str = "static"
    load_steps: int = 1
    dt: float | None = None
    duration: float | None = None
    integrator: str = "implicit_euler"
    output_every: int = 1
    # Dynamic implicit Euler: hold the factorisation across steps (integrators.implicit_euler);
    # false: one float64 factorisation per step (NewtonOptions()).
    hold_factor: bool = True
    # Dynamic: steps between checkpoints. A checkpoint also makes the plant forget the held
    # factorisation (so that a resumed run repeats the uninterrupted one bit for bit): one
    # factorisation per checkpoint, which is why it is not written at every output step.
    checkpoint_every: int = 20
    rayleigh_mass: float = 0.0
    rayleigh_stiffness: float = 0.0
    lumped_mass: bool = False
    tolerance: float = 1e-8

    @property
    def n_steps(self) -> int:
        """Number of load steps (static) or time steps (dynamic)."""
        if self.kind == "static":
            return self.load_steps
        if self.duration is None or self.dt is None:
            raise ValueError("a dynamic solve needs dt and duration (validated by the scene reader)")
        return max(1, math.ceil(self.duration / self.dt - 1e-9))


@dataclass(frozen=True)
class ProbeSpec:
    key: str
    name: str
    point: tuple[float, float, float]  # the body's mesh unit
    body: str = DEFAULT_BODY
    frame_group: str | None = None  # nodes whose rotation is the probe's frame


@dataclass(frozen=True)
class VisualSpec:
    """A surface mesh file (visual or collision model) that follows a body barycentrically."""

    key: str
    name: str
    file: Path  # absolute; coordinates in the body's mesh unit
    body: str = DEFAULT_BODY


@dataclass(frozen=True)
class ControllerSpec:
    """[controller]: what sets the cavity pressures of a dynamic run (kind and its parameters,
    SI; see softquad.scene.controllers)."""

    kind: str
    parameters: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Scene:
    """A validated scene file. `path` is absolute; `text` is the file's content."""

    path: Path
    text: str
    bodies: tuple[BodySpec, ...]
    materials: tuple[MaterialSpec, ...]
    fixed: tuple[FixedSpec, ...] = ()
    ties: tuple[TieSpec, ...] = ()
    gravity: GravitySpec = GravitySpec()
    pressures: tuple[PressureSpec, ...] = ()
    point_loads: tuple[PointLoadSpec, ...] = ()
    point_masses: tuple[PointMassSpec, ...] = ()
    solve: SolveSpec = SolveSpec()
    probes: tuple[ProbeSpec, ...] = ()
    visuals: tuple[VisualSpec, ...] = ()
    controller: ControllerSpec | None = None

    @property
    def directory(self) -> Path:
        return self.path.parent

    @property
    def mesh(self) -> MeshSpec:
        """The mesh of the first body (the only one of a single-body scene)."""
        return self.bodies[0].mesh

    def body(self, name: str) -> BodySpec:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(name)
