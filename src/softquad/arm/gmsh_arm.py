"""The gmsh (OCC) model of one PMSQ arm: boxes, fragments, named surfaces, size fields.

softquad.arm.meshing turns what this returns (RawArmMesh: nodes, tets per body, triangles per
named surface, in gmsh's numbering and orientation) into checked TetMeshes. Kept apart so that
meshing.py holds the levels and the mesh data model, and this file everything that talks to gmsh.
Deterministic for given inputs: fixed algorithms, random seed and one thread (_set_options).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from softquad.arm.geometry import CAVITY_IDS, ArmGeometry
from softquad.errors import MeshError
from softquad.mesh.gmsh_model import gmsh_session

if TYPE_CHECKING:
    from softquad.arm.meshing import MeshSizes

__all__ = ["RawArmMesh", "generate_arm_mesh"]


@dataclass
class RawArmMesh:
    """What comes out of gmsh: node coords, tets per body, triangles per named surface.

    Surface names: "cavity_<i>", "actuator_base", "actuator_tip", "actuator_outer",
    "actuator_slot" (actuator faces on the spine slot), "spine_base", "spine_tip",
    "spine_sides" (spine faces touching the actuator). In a conforming model the slot faces and
    the spine sides are the same triangles.
    """

    points: np.ndarray
    actuator_tets: np.ndarray
    spine_tets: np.ndarray
    surfaces: dict[str, np.ndarray]  # triangles, global node indices, gmsh orientation
    tip_node: int


def generate_arm_mesh(g: ArmGeometry, sizes: MeshSizes, conforming: bool) -> RawArmMesh:
    if conforming:
        return _in_model("softquad_arm", _mesh_conforming, g, sizes)
    act = _in_model("softquad_actuator", _mesh_actuator_only, g, sizes)
    spn = _in_model("softquad_spine", _mesh_spine_only, g, sizes)
    return _concat(act, spn)


def _in_model(name, func, g, sizes) -> RawArmMesh:
    with gmsh_session(name) as gmsh:
        _set_options(gmsh, sizes)
        return func(gmsh, g, sizes)


def _concat(a: RawArmMesh, b: RawArmMesh) -> RawArmMesh:
    off = len(a.points)
    surfaces = dict(a.surfaces)
    for k, v in b.surfaces.items():
        surfaces[k] = v + off
    return RawArmMesh(
        points=np.vstack([a.points, b.points]),
        actuator_tets=a.actuator_tets,
        spine_tets=b.spine_tets + off,
        surfaces=surfaces,
        tip_node=b.tip_node + off,
    )


def _set_options(gmsh, sizes: MeshSizes) -> None:
    opts = {
        "General.Terminal": 0,
        "General.NumThreads": 1,
        "Mesh.Algorithm": 6,  # Frontal-Delaunay 2D
        "Mesh.Algorithm3D": 1,  # Delaunay 3D
        "Mesh.RandomSeed": 1,
        "Mesh.Optimize": 1,
        "Mesh.ElementOrder": 1,
        "Mesh.MeshSizeFromPoints": 0,
        "Mesh.MeshSizeFromCurvature": 0,
        "Mesh.MeshSizeExtendFromBoundary": 0,
        "Mesh.MeshSizeMin": 0.0,
        "Mesh.MeshSizeMax": max(sizes.bulk, sizes.cavity, sizes.spine),
        "Geometry.OCCBoundsUseStl": 0,
    }
    for key, value in opts.items():
        gmsh.option.setNumber(key, value)


def _add_box(occ, lo, hi) -> int:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return occ.addBox(*lo, *(hi - lo))


def _actuator_shell(occ, g: ArmGeometry):
    outer = _add_box(occ, *g.outer_box)
    cavities = [(3, _add_box(occ, *g.cavity_box(i))) for i in CAVITY_IDS]
    shell, _ = occ.cut([(3, outer)], cavities)
    return shell


def _mesh_conforming(gmsh, g: ArmGeometry, sizes: MeshSizes) -> RawArmMesh:
    occ = gmsh.model.occ
    shell = _actuator_shell(occ, g)
    spine_box = _add_box(occ, *g.spine_box)
    tip = occ.addPoint(*g.tip_point)
    # Fragment so that actuator and spine share the interface faces (a conforming mesh), and the
    # tip-centre point becomes a mesh node on the spine's tip face.
    _, out_map = occ.fragment(shell, [(3, spine_box), (0, tip)])
    occ.synchronize()
    spine_vols = [t for d, t in out_map[len(shell)] if d == 3]
    all_vols = {t for _, t in gmsh.model.getEntities(3)}
    if len(spine_vols) != 1 or len(all_vols) != 2:
        raise MeshError(f"unexpected OCC fragment result: volumes {sorted(all_vols)}")
    spine_vol = spine_vols[0]
    (act_vol,) = all_vols - {spine_vol}
    return _mesh_and_extract(gmsh, g, sizes, act_vol, spine_vol)


def _mesh_actuator_only(gmsh, g: ArmGeometry, sizes: MeshSizes) -> RawArmMesh:
    occ = gmsh.model.occ
    shell = _actuator_shell(occ, g)
    body, _ = occ.cut(shell, [(3, _add_box(occ, *g.spine_box))])
    occ.synchronize()
    if len(body) != 1:
        raise MeshError(f"unexpected OCC result for the actuator: {body}")
    return _mesh_and_extract(gmsh, g, sizes, body[0][1], None)


def _mesh_spine_only(gmsh, g: ArmGeometry, sizes: MeshSizes) -> RawArmMesh:
    occ = gmsh.model.occ
    box = _add_box(occ, *g.spine_box)
    tip = occ.addPoint(*g.tip_point)
    out, _ = occ.fragment([(3, box)], [(0, tip)])
    occ.synchronize()
    vols = [t for d, t in gmsh.model.getEntities(3)]
    if len(vols) != 1:
        raise MeshError(f"unexpected OCC result for the spine: {out}")
    return _mesh_and_extract(gmsh, g, sizes, None, vols[0])


def _mesh_and_extract(gmsh, g, sizes, act_vol, spine_vol) -> RawArmMesh:
    surf_names = _classify_surfaces(gmsh, g, act_vol, spine_vol)
    _size_fields(gmsh, sizes, act_vol, spine_vol, surf_names)
    gmsh.model.mesh.generate(3)

    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    node_tags = np.asarray(node_tags, dtype=np.int64)
    index = np.full(node_tags.max() + 1, -1, dtype=np.int64)
    index[node_tags] = np.arange(len(node_tags))
    points = np.asarray(coords, dtype=float).reshape(-1, 3)

    def elements(dim: int, tag: int | None, gmsh_type: int, nn: int) -> np.ndarray:
        if tag is None:
            return np.zeros((0, nn), dtype=np.int64)
        types, _, enodes = gmsh.model.mesh.getElements(dim, tag)
        out = [
            np.asarray(en, dtype=np.int64).reshape(-1, nn)
            for t, en in zip(types, enodes, strict=True)
            if t == gmsh_type
        ]
        if len(out) != len(types):
            raise MeshError(f"unexpected gmsh element types {list(types)} on entity ({dim}, {tag})")
        return index[np.vstack(out)] if out else np.zeros((0, nn), dtype=np.int64)

    surfaces: dict[str, list[np.ndarray]] = {}
    for tag, name in surf_names.items():
        surfaces.setdefault(name, []).append(elements(2, tag, 2, 3))
    if "interface" in surfaces:
        # Conforming model: the slot faces of the actuator ARE the side faces of the spine.
        surfaces["actuator_slot"] = surfaces["spine_sides"] = surfaces.pop("interface")
    tip_node = -1
    if spine_vol is not None:
        tips = [
            t
            for _, t in gmsh.model.getEntities(0)
            if np.allclose(gmsh.model.getValue(0, t, []), g.tip_point, atol=1e-9)
        ]
        if not tips:
            raise MeshError("tip-centre point was lost in the OCC fragment")
        ntags, _, _ = gmsh.model.mesh.getNodes(0, tips[0])
        tip_node = int(index[int(ntags[0])])
    return RawArmMesh(
        points=points,
        actuator_tets=elements(3, act_vol, 4, 4),
        spine_tets=elements(3, spine_vol, 4, 4),
        surfaces={k: np.vstack(v) for k, v in surfaces.items()},
        tip_node=tip_node,
    )


def _classify_surfaces(gmsh, g: ArmGeometry, act_vol, spine_vol) -> dict[int, str]:
    """Name every boundary surface entity by which volume(s) it bounds and where it lies."""
    # OpenCASCADE pads bounding boxes by ~1e-7 m; 1e-6 L was below that for arms <= 100 mm long
    # (docs/calibration.md), while the arm's features are >= 1 mm apart.
    tol = 1e-5 * max(g.length, 1e-3)
    cav_boxes = {i: g.cavity_box(i) for i in CAVITY_IDS}
    slo, shi = g.spine_box

    def within(blo, bhi, lo, hi) -> bool:
        return bool(np.all(blo > lo - tol) and np.all(bhi < hi + tol))

    names: dict[int, str] = {}
    for _, s in gmsh.model.getEntities(2):
        up, _ = gmsh.model.getAdjacencies(2, s)
        vols = {int(v) for v in up}
        x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(2, s)
        blo, bhi = np.array([x0, y0, z0]), np.array([x1, y1, z1])
        if vols == {act_vol, spine_vol}:
            names[s] = "interface"
            continue
        owner = "actuator" if vols == {act_vol} else "spine" if vols == {spine_vol} else None
        if owner is None:
            raise MeshError(f"surface {s} bounds unexpected volumes {sorted(vols)}")
        if x1 < tol:
            names[s] = f"{owner}_base"
        elif x0 > g.length - tol:
            names[s] = f"{owner}_tip"
        elif owner == "spine":
            names[s] = "spine_sides"
        elif within(blo, bhi, slo, shi):
            names[s] = "actuator_slot"
        else:
            for i, (clo, chi) in cav_boxes.items():
                if within(blo, bhi, clo, chi):
                    names[s] = f"cavity_{i}"
                    break
            else:
                names[s] = "actuator_outer"
    if act_vol is not None:
        for i in CAVITY_IDS:
            n = sum(1 for v in names.values() if v == f"cavity_{i}")
            if n != 6:
                raise MeshError(f"cavity_{i} should have 6 faces in the OCC model, found {n}")
    return names


def _size_fields(gmsh, sizes: MeshSizes, act_vol, spine_vol, surf_names) -> None:
    fld = gmsh.model.mesh.field
    fields = []
    if act_vol is not None:
        bulk = fld.add("Constant")
        fld.setNumber(bulk, "VIn", sizes.bulk)
        fld.setNumbers(bulk, "VolumesList", [act_vol])
        fld.setNumber(bulk, "IncludeBoundary", 1)
        cav_surfs = [s for s, n in surf_names.items() if n.startswith("cavity_")]
        dist = fld.add("Distance")
        fld.setNumbers(dist, "SurfacesList", cav_surfs)
        fld.setNumber(dist, "Sampling", 40)
        thr = fld.add("Threshold")
        fld.setNumber(thr, "InField", dist)
        fld.setNumber(thr, "SizeMin", sizes.cavity)
        fld.setNumber(thr, "SizeMax", sizes.bulk)
        fld.setNumber(thr, "DistMin", 0.0)
        fld.setNumber(thr, "DistMax", sizes.grading)
        # Exact size on the cavity faces themselves (the Distance field is only sampled there).
        walls = fld.add("Constant")
        fld.setNumber(walls, "VIn", sizes.cavity)
        fld.setNumbers(walls, "SurfacesList", cav_surfs)
        fld.setNumber(walls, "IncludeBoundary", 1)
        fields += [bulk, thr, walls]
    if spine_vol is not None:
        spine = fld.add("Constant")
        fld.setNumber(spine, "VIn", sizes.spine)
        fld.setNumbers(spine, "VolumesList", [spine_vol])
        fld.setNumber(spine, "IncludeBoundary", 1)
        fields.append(spine)
    both = fld.add("Min")
    fld.setNumbers(both, "FieldsList", fields)
    fld.setAsBackgroundMesh(both)
