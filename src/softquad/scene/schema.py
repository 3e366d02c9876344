"""Scene files: TOML -> validated, frozen dataclasses (no mesh is read here).

`load_scene(path)` parses a scene file with :mod:`tomllib` and validates every key by hand.
Every error is a :class:`softquad.errors.SceneError` whose message starts with the key it is
about (``material[1].mu``; array-of-tables entries are numbered from 0, the ordinal is given
too) and says how to fix it. Unknown keys are refused at every level, with the closest valid
key suggested.

Units: coordinates (fixed/point_load boxes, probe points) are in the mesh's unit
(``[mesh] unit``); every other number is SI (Pa, kg/m^3, m/s^2, s, N, kg, m).
This module is the one place where strings pick classes (material laws, integrators).
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from softquad.errors import SceneError
from softquad.materials import MATERIAL_LAWS
from softquad.mesh.io import UNITS
from softquad.solvers.integrators import INTEGRATORS

__all__ = [
    "ELEMENTS",
    "SOLVE_KINDS",
    "FixedSpec",
    "GravitySpec",
    "MaterialSpec",
    "MeshSpec",
    "PointLoadSpec",
    "PointMassSpec",
    "PressureSpec",
    "ProbeSpec",
    "Scene",
    "SolveSpec",
    "load_scene",
    "parse_scene",
]

ELEMENTS = ("tet4", "tet10")
SOLVE_KINDS = ("static", "dynamic")
COMPONENTS = {"x": 0, "y": 1, "z": 2}


# ------------------------------------------------------------------------------ dataclasses
@dataclass(frozen=True)
class MeshSpec:
    file: Path  # absolute
    unit: str = "m"
    element: str | None = None  # None: keep the file's element order

    @property
    def scale(self) -> float:
        """Metres per mesh unit."""
        return UNITS[self.unit]


@dataclass(frozen=True)
class MaterialSpec:
    key: str  # "material[0]", for error messages
    region: str
    law: str
    mu: float  # Pa
    lam: float  # Pa
    density: float  # kg/m^3


@dataclass(frozen=True)
class Selection:
    """Nodes chosen by a named group or by a box (box in the mesh's unit)."""

    key: str
    group: str | None = None
    box: tuple[float, float, float, float, float, float] | None = None


@dataclass(frozen=True)
class FixedSpec(Selection):
    components: tuple[int, ...] = (0, 1, 2)
    displacement: tuple[float, float, float] | None = None  # m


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
    """Pressure (Pa) in a closed surface: constant, or piecewise linear in (pseudo-)time."""

    key: str
    surface: str
    pressure: float | None = None
    times: tuple[float, ...] | None = None
    values: tuple[float, ...] | None = None

    def at(self, t: float) -> float:
        """Pressure (Pa) at time t: piecewise linear, held constant outside [times]."""
        if self.pressure is not None:
            return self.pressure
        return float(np.interp(t, self.times, self.values))


@dataclass(frozen=True)
class SolveSpec:
    kind: str = "static"
    load_steps: int = 1
    dt: float | None = None
    duration: float | None = None
    integrator: str = "implicit_euler"
    output_every: int = 1
    rayleigh_mass: float = 0.0
    rayleigh_stiffness: float = 0.0
    lumped_mass: bool = False
    tolerance: float = 1e-8

    @property
    def n_steps(self) -> int:
        """Number of load steps (static) or time steps (dynamic)."""
        if self.kind == "static":
            return self.load_steps
        return max(1, math.ceil(self.duration / self.dt - 1e-9))


@dataclass(frozen=True)
class ProbeSpec:
    key: str
    name: str
    point: tuple[float, float, float]  # mesh unit


@dataclass(frozen=True)
class VisualSpec:
    """A surface mesh file (visual or collision model) that follows the body barycentrically."""

    key: str
    name: str
    file: Path  # absolute; coordinates in the mesh's unit


@dataclass(frozen=True)
class Scene:
    """A validated scene file. `path` is absolute; `text` is the file's content."""

    path: Path
    text: str
    mesh: MeshSpec
    materials: tuple[MaterialSpec, ...]
    fixed: tuple[FixedSpec, ...] = ()
    gravity: GravitySpec = GravitySpec()
    pressures: tuple[PressureSpec, ...] = ()
    point_loads: tuple[PointLoadSpec, ...] = ()
    point_masses: tuple[PointMassSpec, ...] = ()
    solve: SolveSpec = SolveSpec()
    probes: tuple[ProbeSpec, ...] = ()
    visuals: tuple[VisualSpec, ...] = ()

    @property
    def directory(self) -> Path:
        return self.path.parent


# ------------------------------------------------------------------------------ helpers
def _ordinal(i: int) -> str:
    n = i + 1
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"


def _fail(key: str, problem: str, fix: str) -> SceneError:
    return SceneError(f"{key}: {problem}. Fix: {fix}")


def _check_keys(table: dict, allowed: tuple[str, ...], where: str) -> None:
    for k in table:
        if k not in allowed:
            close = difflib.get_close_matches(k, allowed, n=1, cutoff=0.5)
            hint = f"did you mean {close[0]!r}?" if close else ""
            key = f"{where}.{k}" if where else k
            raise _fail(
                key,
                f"unknown key {k!r}{' (' + hint + ')' if hint else ''}",
                f"use one of {sorted(allowed)}",
            )


def _table(doc: dict, name: str) -> dict | None:
    v = doc.get(name)
    if v is None:
        return None
    if not isinstance(v, dict):
        raise _fail(name, f"must be a table [{name}], got {type(v).__name__}", f"write [{name}]")
    return v


def _tables(doc: dict, name: str) -> list[tuple[str, dict]]:
    v = doc.get(name)
    if v is None:
        return []
    if isinstance(v, dict):
        raise _fail(
            name,
            f"must be an array of tables [[{name}]], found a single table [{name}]",
            f"write [[{name}]] (double brackets), one block per entry",
        )
    if not isinstance(v, list) or not all(isinstance(t, dict) for t in v):
        raise _fail(name, "must be an array of tables", f"write [[{name}]] blocks")
    return [(f"{name}[{i}]", t) for i, t in enumerate(v)]


def key_label(key: str) -> str:
    """'material[1].mu' -> 'material[1].mu (in the 2nd [[material]])'."""
    head, _, _ = key.partition(".")
    if "[" in head:
        name, idx = head[:-1].split("[")
        return f"{key} (in the {_ordinal(int(idx))} [[{name}]])"
    return key


def _number(table: dict, name: str, where: str, unit: str, default: Any = ...) -> float:
    key = f"{where}.{name}"
    if name not in table:
        if default is ...:
            raise _fail(key_label(key), "is missing", f"add {name} = <number in {unit}>")
        return default
    v = table[name]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _fail(key_label(key), f"must be a number ({unit}), got {v!r}", f"write {name} = 1.0")
    v = float(v)
    if not math.isfinite(v):
        raise _fail(key_label(key), f"must be finite, got {v}", "give a finite number")
    return v


def _positive(table: dict, name: str, where: str, unit: str, default: Any = ...) -> float:
    v = _number(table, name, where, unit, default)
    if v is not None and v <= 0:
        raise _fail(
            key_label(f"{where}.{name}"),
            f"must be > 0 {unit}, got {v:g}",
            f"give a positive {name} in {unit}",
        )
    return v


def _nonnegative(table: dict, name: str, where: str, unit: str, default: float) -> float:
    v = _number(table, name, where, unit, default)
    if v < 0:
        raise _fail(key_label(f"{where}.{name}"), f"must be >= 0 {unit}, got {v:g}", "use 0 or more")
    return v


def _string(table: dict, name: str, where: str, default: Any = ...) -> str:
    key = f"{where}.{name}"
    if name not in table:
        if default is ...:
            raise _fail(key_label(key), "is missing", f'add {name} = "..."')
        return default
    v = table[name]
    if not isinstance(v, str) or not v:
        raise _fail(key_label(key), f"must be a non-empty string, got {v!r}", f'write {name} = "..."')
    return v


def _choice(table: dict, name: str, where: str, choices, default: Any = ...) -> str:
    v = _string(table, name, where, default)
    if v is not None and v not in choices:
        close = difflib.get_close_matches(v, list(choices), n=1, cutoff=0.5)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise _fail(
            key_label(f"{where}.{name}"),
            f"unknown value {v!r}{hint}",
            f"use one of {list(choices)}",
        )
    return v


def _vector(table: dict, name: str, where: str, n: int, unit: str, default: Any = ...):
    key = f"{where}.{name}"
    if name not in table:
        if default is ...:
            raise _fail(key_label(key), "is missing", f"add {name} = [{', '.join(['0.0'] * n)}]")
        return default
    v = table[name]
    ok = isinstance(v, list) and len(v) == n
    ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    if not ok or not all(math.isfinite(float(x)) for x in v):
        raise _fail(
            key_label(key),
            f"must be a list of {n} finite numbers ({unit}), got {v!r}",
            f"write {name} = [{', '.join(['0.0'] * n)}]",
        )
    return tuple(float(x) for x in v)


def _integer(table: dict, name: str, where: str, minimum: int, default: int) -> int:
    key = f"{where}.{name}"
    v = table.get(name, default)
    if isinstance(v, bool) or not isinstance(v, int):
        raise _fail(key_label(key), f"must be an integer, got {v!r}", f"write {name} = {default}")
    if v < minimum:
        raise _fail(key_label(key), f"must be >= {minimum}, got {v}", f"use {name} = {minimum} or more")
    return v


def _boolean(table: dict, name: str, where: str, default: bool) -> bool:
    v = table.get(name, default)
    if not isinstance(v, bool):
        raise _fail(key_label(f"{where}.{name}"), f"must be true or false, got {v!r}", "write true")
    return v


# ------------------------------------------------------------------------------ sections
_TOP = (
    "mesh",
    "material",
    "fixed",
    "gravity",
    "pressure",
    "point_load",
    "point_mass",
    "solve",
    "probe",
    "visual",
)


def _mesh(doc: dict, base: Path) -> MeshSpec:
    t = _table(doc, "mesh")
    if t is None:
        raise _fail("mesh", "the scene has no [mesh] table", '''add [mesh] with file = "part.msh"''')
    _check_keys(t, ("file", "unit", "element"), "mesh")
    f = Path(_string(t, "file", "mesh")).expanduser()
    path = (f if f.is_absolute() else base / f).resolve()
    if not path.is_file():
        raise _fail(
            "mesh.file",
            f"mesh file not found: {path}",
            f"give the path of a .msh, .vtu or .vtk file, relative to the scene file's folder ({base})",
        )
    unit = _choice(t, "unit", "mesh", tuple(UNITS), "m")
    element = _choice(t, "element", "mesh", ELEMENTS, None)
    return MeshSpec(path, unit, element)


def _material(where: str, t: dict) -> MaterialSpec:
    _check_keys(
        t,
        ("region", "law", "mu", "lambda", "youngs_modulus", "poisson_ratio", "density"),
        where,
    )
    region = _string(t, "region", where, "*")
    law = _choice(t, "law", where, tuple(MATERIAL_LAWS))
    lame = [k for k in ("mu", "lambda") if k in t]
    young = [k for k in ("youngs_modulus", "poisson_ratio") if k in t]
    label = key_label(where)
    if lame and young:
        raise _fail(
            label,
            f"gives both {lame} and {young}",
            "give either mu and lambda (Pa) or youngs_modulus (Pa) and poisson_ratio, not both",
        )
    if not lame and not young:
        raise _fail(
            label,
            "gives no elastic constants",
            "add mu and lambda (Pa), or youngs_modulus (Pa) and poisson_ratio",
        )
    if lame:
        mu = _positive(t, "mu", where, "Pa")
        lam = _number(t, "lambda", where, "Pa")
    else:
        E = _positive(t, "youngs_modulus", where, "Pa")
        nu = _number(t, "poisson_ratio", where, "")
        if not -1.0 < nu < 0.5:
            raise _fail(
                key_label(f"{where}.poisson_ratio"),
                f"must lie in (-1, 0.5), got {nu:g} (0.5 is incompressible: infinite lambda)",
                "use e.g. 0.45 or 0.49 for silicone",
            )
        mu = E / (2.0 * (1.0 + nu))
        lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    try:
        MATERIAL_LAWS[law](mu, lam)
    except Exception as exc:  # MaterialError: e.g. lambda out of the law's range
        raise _fail(label, f"invalid {law} constants: {exc}", "change mu / lambda") from exc
    density = _positive(t, "density", where, "kg/m^3")
    return MaterialSpec(where, region, law, mu, lam, density)


def _selection(where: str, t: dict) -> dict:
    has_group, has_box = "group" in t, "box" in t
    if has_group == has_box:
        raise _fail(
            key_label(where),
            "needs exactly one of group or box" + (", got both" if has_group else ""),
            'give group = "<named surface or node set>" or box = [xmin, ymin, zmin, xmax, ymax, '
            "zmax] (mesh unit)",
        )
    if has_group:
        return {"key": where, "group": _string(t, "group", where)}
    box = _vector(t, "box", where, 6, "mesh unit")
    if any(box[a] > box[a + 3] for a in range(3)):
        raise _fail(
            key_label(f"{where}.box"),
            f"min corner {box[:3]} is above max corner {box[3:]} on some axis",
            "write box = [xmin, ymin, zmin, xmax, ymax, zmax]",
        )
    return {"key": where, "box": box}


def _fixed(where: str, t: dict) -> FixedSpec:
    _check_keys(t, ("group", "box", "components", "displacement"), where)
    sel = _selection(where, t)
    comps = t.get("components", ["x", "y", "z"])
    if (
        not isinstance(comps, list)
        or not comps
        or not all(isinstance(c, str) and c in COMPONENTS for c in comps)
        or len(set(comps)) != len(comps)
    ):
        raise _fail(
            key_label(f"{where}.components"),
            f"must be a list of distinct 'x', 'y', 'z', got {comps!r}",
            'write components = ["x", "z"]',
        )
    disp = _vector(t, "displacement", where, 3, "m", None)
    return FixedSpec(**sel, components=tuple(sorted(COMPONENTS[c] for c in comps)), displacement=disp)


def _point_load(where: str, t: dict) -> PointLoadSpec:
    _check_keys(t, ("group", "box", "force"), where)
    return PointLoadSpec(**_selection(where, t), force=_vector(t, "force", where, 3, "N"))


def _point_mass(where: str, t: dict) -> PointMassSpec:
    _check_keys(t, ("group", "box", "mass"), where)
    return PointMassSpec(**_selection(where, t), mass=_positive(t, "mass", where, "kg"))


def _gravity(doc: dict) -> GravitySpec:
    t = _table(doc, "gravity")
    if t is None:
        return GravitySpec()
    _check_keys(t, ("acceleration",), "gravity")
    return GravitySpec(_vector(t, "acceleration", "gravity", 3, "m/s^2"))


def _number_list(t: dict, name: str, where: str, unit: str) -> tuple[float, ...]:
    v = t.get(name)
    ok = isinstance(v, list) and len(v) >= 1
    ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v)
    if not ok or not all(math.isfinite(float(x)) for x in v):
        raise _fail(
            key_label(f"{where}.{name}"),
            f"must be a non-empty list of finite numbers ({unit}), got {v!r}",
            f"write {name} = [0.0, 1.0]",
        )
    return tuple(float(x) for x in v)


def _pressure(where: str, t: dict) -> PressureSpec:
    _check_keys(t, ("surface", "pressure", "times", "values"), where)
    surface = _string(t, "surface", where)
    has_p = "pressure" in t
    has_tv = "times" in t or "values" in t
    if has_p == has_tv:
        raise _fail(
            key_label(where),
            "needs either pressure (Pa) or the lists times (s) and values (Pa)"
            + (", got both" if has_p else ""),
            "give pressure = 2.0e4, or times = [0.0, 1.0] with values = [0.0, 2.0e4]",
        )
    if has_p:
        return PressureSpec(where, surface, pressure=_number(t, "pressure", where, "Pa"))
    times = _number_list(t, "times", where, "s")
    values = _number_list(t, "values", where, "Pa")
    if len(times) != len(values):
        raise _fail(
            key_label(f"{where}.values"),
            f"has {len(values)} entries but times has {len(times)}",
            "give one value (Pa) per time (s)",
        )
    if any(b <= a for a, b in zip(times, times[1:], strict=False)):
        raise _fail(
            key_label(f"{where}.times"),
            f"must increase strictly, got {list(times)}",
            "sort the times and remove duplicates",
        )
    return PressureSpec(where, surface, times=times, values=values)


_SOLVE_COMMON = ("kind", "rayleigh_mass", "rayleigh_stiffness", "lumped_mass", "tolerance")
_SOLVE_STATIC = ("load_steps",)
_SOLVE_DYNAMIC = ("dt", "duration", "integrator", "output_every")


def _solve(doc: dict) -> SolveSpec:
    t = _table(doc, "solve") or {}
    _check_keys(t, _SOLVE_COMMON + _SOLVE_STATIC + _SOLVE_DYNAMIC, "solve")
    kind = _choice(t, "kind", "solve", SOLVE_KINDS, "static")
    other = _SOLVE_DYNAMIC if kind == "static" else _SOLVE_STATIC
    for k in other:
        if k in t:
            other_kind = "dynamic" if kind == "static" else "static"
            raise _fail(
                f"solve.{k}",
                f"applies only to kind = {other_kind!r}, but kind = {kind!r}",
                f"remove {k}, or set kind = {other_kind!r}",
            )
    common = dict(
        rayleigh_mass=_nonnegative(t, "rayleigh_mass", "solve", "1/s", 0.0),
        rayleigh_stiffness=_nonnegative(t, "rayleigh_stiffness", "solve", "s", 0.0),
        lumped_mass=_boolean(t, "lumped_mass", "solve", False),
        tolerance=_positive(t, "tolerance", "solve", "(relative)", 1e-8),
    )
    if kind == "static":
        return SolveSpec(kind, load_steps=_integer(t, "load_steps", "solve", 1, 1), **common)
    dt = _positive(t, "dt", "solve", "s")
    duration = _positive(t, "duration", "solve", "s")
    integrator = _choice(t, "integrator", "solve", INTEGRATORS, "implicit_euler")
    every = _integer(t, "output_every", "solve", 1, 1)
    return SolveSpec(
        kind,
        dt=dt,
        duration=duration,
        integrator=integrator,
        output_every=every,
        **common,
    )


def _probe(where: str, t: dict) -> ProbeSpec:
    _check_keys(t, ("name", "point"), where)
    name = _string(t, "name", where)
    if any(c in name for c in ',"\n'):
        raise _fail(
            key_label(f"{where}.name"),
            f'{name!r} contains , or " or a newline',
            "use letters, digits, _ and -",
        )
    return ProbeSpec(where, name, _vector(t, "point", where, 3, "mesh unit"))


def _visual(where: str, t: dict, base: Path) -> VisualSpec:
    _check_keys(t, ("name", "file"), where)
    name = _string(t, "name", where)
    f = (base / _string(t, "file", where)).resolve()
    if not f.is_file():
        raise _fail(
            key_label(f"{where}.file"),
            f"surface mesh file {f} does not exist",
            "give a path relative to the scene file (any triangle mesh meshio reads: .stl, .obj, .vtu, .msh)",
        )
    return VisualSpec(where, name, f)


def _unique(items, attr: str, what: str) -> None:
    seen: dict[str, str] = {}
    for it in items:
        v = getattr(it, attr)
        if v in seen:
            raise _fail(
                key_label(f"{it.key}.{attr}"),
                f"{what} {v!r} is also used by {seen[v]}",
                f"give each {what} once",
            )
        seen[v] = it.key


# ------------------------------------------------------------------------------ entry points
def parse_scene(doc: dict, path: str | Path, text: str = "") -> Scene:
    """Validate a parsed TOML document; `path` is the scene file (relative paths resolve from
    its folder)."""
    path = Path(path).resolve()
    _check_keys(doc, _TOP, "")
    mesh = _mesh(doc, path.parent)
    materials = tuple(_material(w, t) for w, t in _tables(doc, "material"))
    if not materials:
        raise _fail(
            "material",
            "the scene has no [[material]]",
            'add [[material]] with region = "*", law, mu, lambda and density',
        )
    _unique(materials, "region", "region")
    pressures = tuple(_pressure(w, t) for w, t in _tables(doc, "pressure"))
    _unique(pressures, "surface", "pressure surface")
    probes = tuple(_probe(w, t) for w, t in _tables(doc, "probe"))
    _unique(probes, "name", "probe name")
    visuals = tuple(_visual(w, t, path.parent) for w, t in _tables(doc, "visual"))
    _unique(visuals, "name", "visual name")
    return Scene(
        path=path,
        text=text,
        mesh=mesh,
        materials=materials,
        fixed=tuple(_fixed(w, t) for w, t in _tables(doc, "fixed")),
        gravity=_gravity(doc),
        pressures=pressures,
        point_loads=tuple(_point_load(w, t) for w, t in _tables(doc, "point_load")),
        point_masses=tuple(_point_mass(w, t) for w, t in _tables(doc, "point_mass")),
        solve=_solve(doc),
        probes=probes,
        visuals=visuals,
    )


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file (TOML). Raises SceneError naming the key and the fix."""
    p = Path(path).expanduser()
    absolute = p.resolve()
    if not p.is_file():
        what = "is a directory" if p.is_dir() else "does not exist"
        raise SceneError(
            f"scene file {absolute} {what}. Fix: give the path of a .toml scene file (cwd is {Path.cwd()})"
        )
    text = p.read_text(encoding="utf-8")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(
            f"{absolute}: TOML syntax error: {exc}. Fix: correct the file at that line "
            "(strings need quotes, tables are [name] or [[name]], one key = value per line)"
        ) from exc
    return parse_scene(doc, absolute, text)
