"""Geometry of one PMSQ soft pneumatic arm (paper sec. II-B, II-C), in metres.

Axes: the arm runs along +x from the frame (x = 0) to the tip (x = L); y is horizontal, z is up,
gravity is -z. The actuator is a DragonSkin 30 box with four long air cavities in a 2x2
arrangement around a TPU spine. The spine is a thin VERTICAL plate (in the x-z plane, thin in y),
stiff against vertical loads and compliant in the horizontal plane; it runs the full length in a
matching through-slot of the actuator. Actuator and spine are both fixed at x = 0; the tip end is
free (the motor sits there).

Cavity numbering follows the paper's demand matrix (eq. 5):
``d1 = ex - ey - ez, d2 = ex + ey - ez, d3 = ex - ey + ez, d4 = ex + ey + ez``.
Pressurising a cavity elongates its side, so the arm bends AWAY from it; cavity i must drive the
tip toward sign(row i) in (y, z). Hence

=========  ==============  ======================  ==========
cavity     centre (y, z)   drives the tip toward   pair
=========  ==============  ======================  ==========
1          (+y, +z)        (-y, -z)                right
2          (-y, +z)        (+y, -z)                left
3          (+y, -z)        (-y, +z)                right
4          (-y, -z)        (+y, +z)                left
=========  ==============  ======================  ==========

Cavities 2 and 4 (y < 0) form the 'left' pair and 1, 3 (y > 0) the 'right' pair (paper eq. 2-3;
'left' as seen from the tip looking back at the frame: that viewer faces -x with z up, so their
right hand points to +y).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from softquad.errors import MeshError

#: Sign of the cavity centre in (y, z), by cavity number (paper eq. 5, see module docstring).
CAVITY_SIGNS: dict[int, tuple[int, int]] = {1: (+1, +1), 2: (-1, +1), 3: (+1, -1), 4: (-1, -1)}
#: Cavities merged into P_left (paper eq. 2): y < 0.
LEFT_CAVITIES: tuple[int, int] = (2, 4)
#: Cavities merged into P_right (paper eq. 3): y > 0.
RIGHT_CAVITIES: tuple[int, int] = (1, 3)
CAVITY_IDS: tuple[int, ...] = (1, 2, 3, 4)


@dataclass(frozen=True)
class ArmGeometry:
    """Dimensions of one arm, all in metres (the paper gives none; reasons in docs/arm-geometry.md).

    Sized for a ~1 kg quadrotor with 5-inch (127 mm) propellers, whose motor centres sit about
    120-130 mm from the hub; a frame plate of ~25 mm radius plus a 110 mm arm puts the motor at
    ~135 mm, which clears a 127 mm propeller disc from its neighbour by ~60 mm.

    Attributes:
        length: actuator (and spine) length along x, 110 mm: frame edge to motor mount.
        width: cross-section extent in y, 26 mm: room for two 8.5 mm cavities, the 2 mm spine,
            two 1.5 mm slot walls and two 2 mm outer walls.
        height: cross-section extent in z, 20 mm: two 7 mm cavities, the 2 mm septum and two 2 mm
            outer walls; a flatter-than-wide section favours horizontal bending.
        outer_wall: silicone outer wall (sides in y, top and bottom in z), 2 mm: the thinnest wall
            that moulds reliably in DragonSkin 30 and survives ~100 kPa without ballooning.
        spine_thickness: TPU spine plate thickness in y, 2 mm: bending stiffness in y is
            ~ t^3, so a thin plate keeps the arm compliant horizontally.
        spine_height: spine plate height in z, 10 mm: stiffness in z ~ h^3 is (10/2)^2 = 25x that
            in y, which carries the motor weight and thrust, while still letting the pressures
            move the tip vertically: the paper's PI experiment reaches +-1 cm in z. With a
            16 mm spine the two lower cavities at Pmax lifted the coarse-mesh tip only 4.7 mm,
            so those targets were unreachable; 10 mm gives 12.5 mm (measured, see docs).
        slot_wall: silicone between the spine slot and each inner cavity wall (y), 1.5 mm.
        septum: horizontal silicone wall at z = 0 separating top and bottom cavities, 2 mm.
        cavity_start: x of the proximal cavity end, 8 mm: the proximal end wall (and room for the
            inlet channels at the frame).
        cavity_end: x of the distal cavity end, 98 mm: a 12 mm distal end cap that carries the
            motor mount.
        tip_mass_kg: point mass at the tip (motor + propeller). 0.0 by default because the
            paper's SOFA model has none; ~0.04 kg is realistic for a 2306 motor with a 5-inch
            propeller. Only carried here; the physics is elsewhere.
    """

    length: float = 0.110
    width: float = 0.026
    height: float = 0.020
    outer_wall: float = 0.002
    spine_thickness: float = 0.002
    spine_height: float = 0.010
    slot_wall: float = 0.0015
    septum: float = 0.002
    cavity_start: float = 0.008
    cavity_end: float = 0.098
    tip_mass_kg: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise MeshError(f"ArmGeometry.{f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise MeshError(f"ArmGeometry.{f.name} must be finite, got {value!r}")
            object.__setattr__(self, f.name, float(value))
            if f.name == "tip_mass_kg":
                if value < 0:
                    raise MeshError(f"ArmGeometry.tip_mass_kg must be >= 0 kg, got {value!r}")
            elif value <= 0:
                raise MeshError(f"ArmGeometry.{f.name} must be > 0 (metres), got {value!r}")
        if self.length > 2.0 or self.width > 1.0 or self.height > 1.0:
            raise MeshError(
                "ArmGeometry dimensions are in metres: length must be <= 2 m and width, height "
                f"<= 1 m (got length={self.length}, width={self.width}, height={self.height}); "
                "did you pass millimetres?"
            )
        self._check(
            "spine_thickness",
            self.spine_thickness < self.width,
            f"spine_thickness ({self.spine_thickness} m) must be < width ({self.width} m)",
        )
        self._check(
            "spine_height",
            self.spine_height < self.height,
            f"spine_height ({self.spine_height} m) must be < height ({self.height} m) so that "
            "silicone covers the spine slot above and below",
        )
        y_in, y_out = self.cavity_y_range
        self._check(
            "slot_wall",
            y_in < y_out,
            "cavities do not fit in y: spine_thickness/2 + slot_wall "
            f"({y_in} m) must be < width/2 - outer_wall ({y_out} m); reduce slot_wall, "
            "outer_wall or spine_thickness, or increase width",
        )
        z_in, z_out = self.cavity_z_range
        self._check(
            "septum",
            z_in < z_out,
            f"cavities do not fit in z: septum/2 ({z_in} m) must be < height/2 - outer_wall "
            f"({z_out} m); reduce septum or outer_wall, or increase height",
        )
        self._check(
            "cavity_start",
            self.cavity_start < self.cavity_end,
            f"cavity_start ({self.cavity_start} m) must be < cavity_end ({self.cavity_end} m)",
        )
        self._check(
            "cavity_end",
            self.cavity_end < self.length,
            f"cavity_end ({self.cavity_end} m) must be < length ({self.length} m) so that a "
            "distal end cap closes the cavities",
        )

    @staticmethod
    def _check(field_name: str, ok: bool, message: str) -> None:
        if not ok:
            raise MeshError(f"invalid ArmGeometry.{field_name}: {message}")

    # ------------------------------------------------------------------ derived quantities
    @property
    def cavity_y_range(self) -> tuple[float, float]:
        """(inner, outer) |y| of every cavity (m)."""
        return self.spine_thickness / 2 + self.slot_wall, self.width / 2 - self.outer_wall

    @property
    def cavity_z_range(self) -> tuple[float, float]:
        """(inner, outer) |z| of every cavity (m)."""
        return self.septum / 2, self.height / 2 - self.outer_wall

    @property
    def cavity_length(self) -> float:
        return self.cavity_end - self.cavity_start

    @property
    def cavity_width(self) -> float:
        """Cavity extent in y (m)."""
        lo, hi = self.cavity_y_range
        return hi - lo

    @property
    def cavity_height(self) -> float:
        """Cavity extent in z (m)."""
        lo, hi = self.cavity_z_range
        return hi - lo

    @property
    def cavity_volume(self) -> float:
        """Rest volume of ONE cavity (m^3); all four are equal."""
        return self.cavity_length * self.cavity_width * self.cavity_height

    def cavity_box(self, cavity: int) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) corners of cavity `cavity` (1..4) in metres; see the module docstring."""
        if cavity not in CAVITY_SIGNS:
            raise MeshError(f"cavity must be one of {CAVITY_IDS}, got {cavity!r}")
        sy, sz = CAVITY_SIGNS[cavity]
        y_in, y_out = self.cavity_y_range
        z_in, z_out = self.cavity_z_range
        ys = sorted((sy * y_in, sy * y_out))
        zs = sorted((sz * z_in, sz * z_out))
        lo = np.array([self.cavity_start, ys[0], zs[0]])
        hi = np.array([self.cavity_end, ys[1], zs[1]])
        return lo, hi

    def cavity_centre(self, cavity: int) -> np.ndarray:
        lo, hi = self.cavity_box(cavity)
        return 0.5 * (lo + hi)

    @property
    def outer_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of the actuator's outer box (m)."""
        return (
            np.array([0.0, -self.width / 2, -self.height / 2]),
            np.array([self.length, self.width / 2, self.height / 2]),
        )

    @property
    def spine_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of the spine plate, which is also the actuator's slot (m)."""
        return (
            np.array([0.0, -self.spine_thickness / 2, -self.spine_height / 2]),
            np.array([self.length, self.spine_thickness / 2, self.spine_height / 2]),
        )

    @property
    def spine_volume(self) -> float:
        return self.length * self.spine_thickness * self.spine_height

    @property
    def actuator_volume(self) -> float:
        """Silicone volume: outer box - spine slot - 4 cavities (m^3)."""
        outer = self.length * self.width * self.height
        return outer - self.spine_volume - 4 * self.cavity_volume

    @property
    def tip_point(self) -> np.ndarray:
        """The material point at the tip centre (x = L, y = 0, z = 0), in metres."""
        return np.array([self.length, 0.0, 0.0])

    @property
    def min_wall(self) -> float:
        """Thinnest silicone wall or plate (m); the mesh must put >= 1 element through it."""
        return min(
            self.outer_wall,
            self.slot_wall,
            self.septum,
            self.cavity_start,
            self.length - self.cavity_end,
            (self.height - self.spine_height) / 2,
            self.spine_thickness,
        )

    def as_dict(self) -> dict[str, float]:
        return asdict(self)
