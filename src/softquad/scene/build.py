"""Scene -> Model: read the mesh, resolve groups, boxes and probes, build the softquad Model.

Checks that need the mesh are made here (unknown groups and regions, boxes that select no
node, open pressure surfaces, probes outside the body) and reported as SceneError with the
scene key they come from.
"""

from __future__ import annotations

import contextlib
import io
import sys
from dataclasses import dataclass

import numpy as np

from softquad.errors import MeshError, SceneError
from softquad.fem.locate import locate_points
from softquad.materials import MATERIAL_LAWS
from softquad.mesh.checks import check_closed_surface
from softquad.mesh.io import read_mesh
from softquad.mesh.quadratic import to_tet10
from softquad.mesh.tetmesh import TetMesh
from softquad.model.model import (
    Body,
    Cavity,
    Fixed,
    MappedSurface,
    MaterialAssignment,
    Model,
    PointLoad,
    PointMass,
    Probe,
)
from softquad.scene.schema import PressureSpec, Scene, Selection, key_label

__all__ = ["BODY_NAME", "BuiltScene", "build_model", "load_scene_mesh", "select_nodes"]

#: A scene file describes one body; this is its name in the Model.
BODY_NAME = "body"


@dataclass(frozen=True)
class BuiltScene:
    """What `softquad solve` runs: the Model, its mesh (m) and the cavity pressure schedules
    (in Model.cavities order)."""

    scene: Scene
    mesh: TetMesh
    model: Model
    pressures: tuple[PressureSpec, ...]

    def cavity_pressures(self, t: float) -> np.ndarray:
        """Cavity pressures (Pa) at (pseudo-)time t, in Model.cavities order."""
        return np.array([p.at(t) for p in self.pressures], dtype=float)


def load_scene_mesh(scene: Scene) -> TetMesh:
    """Read the scene's mesh (in metres) at the requested element order."""
    chatter = io.StringIO()  # meshio's gmsh reader prints to stdout; keep stdout for results
    try:
        with contextlib.redirect_stdout(chatter):
            mesh = read_mesh(scene.mesh.file, unit=scene.mesh.unit)
    except MeshError as exc:
        raise SceneError(
            f"mesh.file: {exc}. Fix: give a readable tetrahedral mesh (.msh with physical "
            "groups, .vtu or .vtk) and the right [mesh] unit"
        ) from exc
    if chatter.getvalue().strip():
        print(chatter.getvalue().strip(), file=sys.stderr)
    if scene.mesh.element == "tet10" and not mesh.is_quadratic:
        mesh = to_tet10(mesh)
    elif scene.mesh.element == "tet4" and mesh.is_quadratic:
        raise SceneError(
            f"mesh.element: is 'tet4' but {scene.mesh.file} has 10-node tets. Fix: set "
            "element = 'tet10' (or remove it to keep the file's order), or remesh with tet4"
        )
    return mesh


def _known_groups(mesh: TetMesh) -> list[str]:
    return sorted(set(mesh.node_sets) | set(mesh.surfaces) | set(mesh.region_names))


def select_nodes(mesh: TetMesh, sel: Selection, scale: float) -> np.ndarray:
    """Node indices of a named group (node set, surface or region) or of a box (mesh unit)."""
    if sel.group is not None:
        g = sel.group
        if g in mesh.node_sets or g in mesh.surfaces:
            return mesh.nodes_of(g)
        if g in mesh.region_names:
            return np.unique(mesh.tets[mesh.tet_regions == mesh.region_names[g]])
        raise SceneError(
            f"{key_label(sel.key + '.group')}: the mesh has no group named {g!r}. Fix: use one of "
            f"its groups {_known_groups(mesh) or '(none: add physical groups to the mesh)'}, "
            "or a box"
        )
    box = np.asarray(sel.box, dtype=float) * scale
    lo, hi = mesh.bounding_box()
    tol = 1e-9 * float(np.linalg.norm(hi - lo))  # nodes exactly on the box faces count
    nodes = mesh.nodes_in_box(box[:3], box[3:], tol=tol)
    if len(nodes) == 0:
        s = 1.0 / scale
        raise SceneError(
            f"{key_label(sel.key + '.box')}: box {list(sel.box)} selects no nodes. Fix: the box is "
            "in the mesh's unit; the mesh spans "
            f"{(lo * s).tolist()} to {(hi * s).tolist()} (mesh unit)"
        )
    return nodes


def _materials(scene: Scene, mesh: TetMesh) -> tuple[MaterialAssignment, ...]:
    known = sorted(mesh.region_names)
    out = []
    for m in scene.materials:
        if m.region != "*" and m.region not in mesh.region_names:
            raise SceneError(
                f"{key_label(m.key + '.region')}: the mesh has no region {m.region!r}. Fix: use "
                f"one of its regions {known or '(none: no named 3D physical groups)'}, "
                'or "*" for all'
            )
        law = MATERIAL_LAWS[m.law](m.mu, m.lam)
        out.append(MaterialAssignment(law, m.density, m.region))
    # Every tet needs a material: a "*" entry covers the rest.
    if not any(m.region == "*" for m in scene.materials):
        covered = {mesh.region_names[m.region] for m in scene.materials}
        names = {v: k for k, v in mesh.region_names.items()}
        missing = sorted(
            {names.get(int(r), f"<unnamed region id {int(r)}>") for r in mesh.tet_regions}
            - {names[c] for c in covered}
        )
        if missing:
            raise SceneError(
                f"material: regions {missing} have no material. Fix: add a [[material]] with "
                'region = "<name>" for each, or one with region = "*"'
            )
    return tuple(out)


def _cavities(scene: Scene, mesh: TetMesh) -> tuple[Cavity, ...]:
    out = []
    for p in scene.pressures:
        key = key_label(p.key + ".surface")
        if p.surface not in mesh.surfaces:
            raise SceneError(
                f"{key}: the mesh has no surface named {p.surface!r}. Fix: use one of its "
                f"surfaces {sorted(mesh.surfaces) or '(none: add 2D physical groups)'}"
            )
        try:
            check_closed_surface(mesh, p.surface)
        except MeshError as exc:
            raise SceneError(
                f"{key}: surface {p.surface!r} is not a closed surface: {exc}. Fix: a pressure "
                "surface must be all the walls of a cavity (a closed, consistently oriented sheet)"
            ) from exc
        out.append(Cavity(p.surface, BODY_NAME, p.surface))
    return tuple(out)


def _probes(scene: Scene, mesh: TetMesh) -> tuple[Probe, ...]:
    out = []
    s = scene.mesh.scale
    for p in scene.probes:
        point = np.asarray(p.point, dtype=float) * s
        try:
            locate_points(mesh.points, mesh.tets, point, what=f"probe {p.name!r}")
        except MeshError as exc:
            lo, hi = mesh.bounding_box()
            raise SceneError(
                f"{key_label(p.key + '.point')}: point {list(p.point)} (mesh unit) of probe "
                f"{p.name!r} lies outside the mesh. Fix: give a material point inside the "
                "body; the mesh spans "
                f"{(lo / s).tolist()} to {(hi / s).tolist()} (mesh unit)"
            ) from exc
        out.append(Probe(p.name, BODY_NAME, point))
    return tuple(out)


def _visuals(scene: Scene, mesh: TetMesh) -> tuple[MappedSurface, ...]:
    import meshio

    out = []
    for v in scene.visuals:
        try:
            m = meshio.read(v.file)
        except Exception as exc:  # meshio raises many types
            raise SceneError(
                f"{key_label(v.key + '.file')}: cannot read {v.file}: {exc}. Fix: give a triangle "
                "surface mesh meshio reads (.stl, .obj, .vtu, .msh)"
            ) from exc
        tris = [c.data for c in m.cells if c.type == "triangle"]
        if not tris:
            raise SceneError(
                f"{key_label(v.key + '.file')}: {v.file} has no triangles (cell types "
                f"{sorted({c.type for c in m.cells})}). Fix: export the surface as triangles"
            )
        points = np.asarray(m.points[:, :3], dtype=float) * scene.mesh.scale
        try:
            locate_points(mesh.points, mesh.tets, points, what=f"visual {v.name!r} point")
        except MeshError as exc:
            raise SceneError(
                f"{key_label(v.key + '.file')}: {exc}. Fix: the surface must lie in the body"
            ) from exc
        out.append(MappedSurface(v.name, BODY_NAME, points, np.vstack(tris)))
    return tuple(out)


def build_model(scene: Scene, mesh: TetMesh | None = None) -> BuiltScene:
    """Turn a validated Scene into a Model (and the pressure schedules to run it with)."""
    mesh = load_scene_mesh(scene) if mesh is None else mesh
    s = scene.mesh.scale
    fixed = tuple(
        Fixed(
            BODY_NAME,
            select_nodes(mesh, f, s),
            components=f.components,
            displacement=None if f.displacement is None else np.asarray(f.displacement),
        )
        for f in scene.fixed
    )
    loads = tuple(
        PointLoad(BODY_NAME, select_nodes(mesh, p, s), np.asarray(p.force, dtype=float))
        for p in scene.point_loads
    )
    masses = tuple(PointMass(BODY_NAME, select_nodes(mesh, p, s), p.mass) for p in scene.point_masses)
    model = Model(
        bodies=(Body(BODY_NAME, mesh, _materials(scene, mesh)),),
        fixed=fixed,
        cavities=_cavities(scene, mesh),
        point_loads=loads,
        point_masses=masses,
        probes=_probes(scene, mesh),
        mapped_surfaces=_visuals(scene, mesh),
        gravity=np.asarray(scene.gravity.acceleration, dtype=float),
        rayleigh_mass=scene.solve.rayleigh_mass,
        rayleigh_stiffness=scene.solve.rayleigh_stiffness,
        lumped_mass=scene.solve.lumped_mass,
    )
    return BuiltScene(scene, mesh, model, scene.pressures)
