"""Tetrahedral meshes of one PMSQ arm with gmsh (OCC kernel), paper sec. II-C.

The actuator is the outer box minus the four cavity boxes and the spine slot; the spine is the
plate in the slot. Meshed with linear tets (10-node tets are made by `softquad.mesh.to_tet10`,
exact here because every face is planar), in one of two ways:

- ``conforming=False`` (default): actuator and spine are meshed as two OCC models, each with
  its own nodes. Their interface surfaces coincide in space but their meshes do not match
  (measured at the coarse level: 12 of the actuator's 122 interface nodes sit on a spine
  node), so the coupling is a tie that embeds one side in the other's tets; ``body`` is None.
- ``conforming=True``: one OCC model, the shell fragmented with the spine plate, meshed once
  into one TetMesh ``body`` with regions "actuator" (id 1) and "spine" (id 2) sharing the
  interface nodes; ``actuator`` and ``spine`` are None.

Every mesh goes through `softquad.mesh.check_mesh`, like every other generator's; gmsh runs in
`softquad.mesh.gmsh_session`, and surfaces are oriented with `softquad.mesh.orient_faces`.
`softquad.arm.export` writes the meshes to one file a scene can name.

Cavity walls (surfaces "cavity_1".."cavity_4") are faces of the actuator tets, each a closed
surface oriented with its normals pointing OUT of the air volume (into the silicone), so the
enclosed volume ``sum(x0 . (x1 x x2)) / 6`` is positive. Every other named surface ("base",
"spine_interface", "actuator_interface", ...) is oriented outward from the body it belongs to.
Cavity numbering and positions: see `softquad.arm.geometry` (cavity 1 at (+y, +z), 2 at (-y, +z),
3 at (+y, -z), 4 at (-y, -z)).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from softquad.arm.geometry import CAVITY_IDS, ArmGeometry
from softquad.arm.gmsh_arm import RawArmMesh, generate_arm_mesh
from softquad.errors import MeshError
from softquad.mesh.bodies import submesh
from softquad.mesh.checks import check_closed_triangles, check_mesh, reorient_tets
from softquad.mesh.faces import orient_faces
from softquad.mesh.quadratic import to_tet10
from softquad.mesh.tetmesh import TetMesh, signed_tet_volumes

#: Paper sec. II-C: actuator tets, spine tets, cavity wall triangles (all four cavities).
PAPER_COUNTS: Mapping[str, int] = MappingProxyType(
    {"actuator_tets": 19466, "spine_tets": 7648, "cavity_triangles": 8056}
)
ACTUATOR_REGION_ID = 1
SPINE_REGION_ID = 2


@dataclass(frozen=True)
class MeshSizes:
    """Target element sizes (m): silicone bulk, cavity walls (graded to bulk), spine plate."""

    bulk: float
    cavity: float
    spine: float
    grading: float = 0.004  # distance (m) over which the cavity size grows to the bulk size

    def __post_init__(self) -> None:
        for name in ("bulk", "cavity", "spine", "grading"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise MeshError(f"MeshSizes.{name} must be a positive length in m, got {value!r}")


#: Named mesh levels. "paper" is tuned to within 10 % of PAPER_COUNTS for the default geometry.
MESH_LEVELS: Mapping[str, MeshSizes] = MappingProxyType(
    {
        "tiny": MeshSizes(bulk=0.030, cavity=0.030, spine=0.030),
        "coarse": MeshSizes(bulk=0.006, cavity=0.006, spine=0.005),
        "medium": MeshSizes(bulk=0.0045, cavity=0.003, spine=0.0022, grading=0.001),
        "paper": MeshSizes(bulk=0.0032, cavity=0.0019, spine=0.0012, grading=0.001),
    }
)


@dataclass(frozen=True)
class ArmMeshes:
    """The meshes of one arm (coordinates in metres).

    actuator: region "actuator"; surfaces "cavity_1".."cavity_4" (closed, normals out of the air),
        "base" (x = 0 faces), "spine_interface" (faces touching the spine); node sets "base",
        "tip_face" (x = L). None when conforming.
    spine: region "spine"; surfaces "base", "tip_face", "actuator_interface"; node sets "base",
        "tip_face", "tip_centre" (the node at `tip_point`). None when conforming.
    body: conforming mesh with regions "actuator" (1) and "spine" (2) sharing interface nodes;
        surfaces "cavity_1".."cavity_4", "base" (both regions), "actuator_base", "spine_base",
        "interface" (normals from spine into actuator); node sets "base", "tip_face",
        "interface", "tip_centre". None when not conforming.
    counts: "actuator_tets", "spine_tets", "cavity_triangles" (sum over the four cavities),
        "cavity_<i>_triangles", "actuator_nodes", "spine_nodes", "nodes".
    tip_point: the material point at the tip centre (L, 0, 0), m.
    """

    geometry: ArmGeometry
    level: str
    conforming: bool
    order: int
    actuator: TetMesh | None
    spine: TetMesh | None
    body: TetMesh | None
    counts: Mapping[str, int] = field(default_factory=dict)
    tip_point: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        object.__setattr__(self, "counts", MappingProxyType(dict(self.counts)))
        tip = np.array(self.geometry.tip_point if self.tip_point is None else self.tip_point, dtype=float)
        tip.setflags(write=False)
        object.__setattr__(self, "tip_point", tip)

    def meshes(self) -> dict[str, TetMesh]:
        """The TetMeshes present, by attribute name."""
        out = {"actuator": self.actuator, "spine": self.spine, "body": self.body}
        return {k: v for k, v in out.items() if v is not None}


def resolve_level(level: str | MeshSizes) -> tuple[str, MeshSizes]:
    """(name, sizes) of a level name or an explicit MeshSizes."""
    if isinstance(level, MeshSizes):
        return "custom", level
    if level not in MESH_LEVELS:
        raise MeshError(f"unknown mesh level {level!r}; choose one of {sorted(MESH_LEVELS)}")
    return level, MESH_LEVELS[level]


def mesh_arm(
    geometry: ArmGeometry,
    level: str | MeshSizes = "coarse",
    conforming: bool = False,
    order: int = 1,
    verbose: bool = False,
) -> ArmMeshes:
    """Mesh one arm with gmsh. Deterministic for given inputs (fixed algorithm, seed, 1 thread).

    level: "tiny" (~600 tets, elements larger than the walls: plumbing tests only),
        "coarse" (default, ~4.5k tets), "medium" (~12k), "paper" (within 10 % of the
        paper's 19,466 / 7,648 tets and 8,056 cavity triangles), or an explicit MeshSizes.
    order: 1 (4-node tets) or 2 (10-node tets, straight-sided).
    """
    if not isinstance(geometry, ArmGeometry):
        raise MeshError(f"geometry must be an ArmGeometry, got {type(geometry).__name__}")
    if order not in (1, 2):
        raise MeshError(f"order must be 1 (4-node tets) or 2 (10-node tets), got {order!r}")
    name, sizes = resolve_level(level)
    t0 = time.perf_counter()
    raw = generate_arm_mesh(geometry, sizes, bool(conforming))
    meshes = _assemble(geometry, raw, name, bool(conforming), order)
    if verbose:
        print(f"mesh_arm({name!r}): {dict(meshes.counts)} in {time.perf_counter() - t0:.2f} s")
    return meshes


# ======================================================================== raw -> TetMesh
def _checked(mesh: TetMesh) -> TetMesh:
    """check_mesh, like every other generator; the arm meshes need no fixes."""
    checked, _ = check_mesh(mesh, fix_orientation=False)
    return checked


def _positive(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    return reorient_tets(tets, signed_tet_volumes(points, tets))


def _assemble(g: ArmGeometry, raw: RawArmMesh, level: str, conforming: bool, order: int):
    pts = raw.points
    act = _positive(pts, raw.actuator_tets)
    spn = _positive(pts, raw.spine_tets)
    s = raw.surfaces
    cav = {}
    for i in CAVITY_IDS:
        name = f"cavity_{i}"
        # Normals out of the air, i.e. into the silicone tet each wall triangle bounds.
        cav[name] = orient_faces(act, s[name], outward=False, name=name)
        check_closed_triangles(cav[name], name)
    act_base = orient_faces(act, s["actuator_base"], name="base")
    spn_base = orient_faces(spn, s["spine_base"], name="base")
    spn_tip = orient_faces(spn, s["spine_tip"], name="tip_face")
    iface_act = orient_faces(act, s["actuator_slot"], name="spine_interface")
    iface_spn = orient_faces(spn, s["spine_sides"], name="actuator_interface")
    tol = 1e-9 * g.length
    base_nodes = np.flatnonzero(pts[:, 0] <= tol)
    tip_nodes = np.flatnonzero(pts[:, 0] >= g.length - tol)
    tip_centre = np.array([raw.tip_node])
    sets = {"base": base_nodes, "tip_face": tip_nodes}

    counts = {
        "actuator_tets": len(act),
        "spine_tets": len(spn),
        "cavity_triangles": sum(len(v) for v in cav.values()),
        **{f"{k}_triangles": len(v) for k, v in cav.items()},
    }
    tets = np.vstack([act, spn])
    regions = np.concatenate([np.full(len(act), ACTUATOR_REGION_ID), np.full(len(spn), SPINE_REGION_ID)])
    region_names = {"actuator": ACTUATOR_REGION_ID, "spine": SPINE_REGION_ID}
    if conforming:
        body = TetMesh(
            points=pts,
            tets=tets,
            tet_regions=regions,
            region_names=region_names,
            node_sets={
                **sets,
                "interface": np.unique(iface_spn),
                "tip_centre": tip_centre,
            },
            surfaces={
                **cav,
                "base": np.vstack([act_base, spn_base]),
                "actuator_base": act_base,
                "spine_base": spn_base,
                "interface": iface_spn,
            },
        )
        body = _checked(to_tet10(body) if order == 2 else body)
        actuator = spine = None
        counts.update(nodes=body.n_nodes, actuator_nodes=len(np.unique(body.tets[regions == 1])))
        counts["spine_nodes"] = len(np.unique(body.tets[regions == SPINE_REGION_ID]))
    else:
        # Both bodies side by side (their nodes are separate), named as in an exported file;
        # each body is then the submesh of its region.
        both = TetMesh(
            points=pts,
            tets=tets,
            tet_regions=regions,
            region_names=region_names,
            node_sets={
                **{f"actuator_{k}": np.intersect1d(v, act) for k, v in sets.items()},
                **{f"spine_{k}": np.intersect1d(v, spn) for k, v in sets.items()},
                "tip_centre": tip_centre,
            },
            surfaces={
                **cav,
                "actuator_base": act_base,
                "spine_interface": iface_act,
                "spine_base": spn_base,
                "tip_face": spn_tip,
                "actuator_interface": iface_spn,
            },
        )
        body = None
        actuator, spine = (
            submesh(both, name, rename={f"{name}_base": "base", f"{name}_tip_face": "tip_face"})
            for name in ("actuator", "spine")
        )
        if order == 2:
            actuator, spine = to_tet10(actuator), to_tet10(spine)
        actuator, spine = _checked(actuator), _checked(spine)
        counts.update(actuator_nodes=actuator.n_nodes, spine_nodes=spine.n_nodes)
        counts["nodes"] = actuator.n_nodes + spine.n_nodes
    return ArmMeshes(
        geometry=g,
        level=level,
        conforming=conforming,
        order=order,
        actuator=actuator,
        spine=spine,
        body=body,
        counts=counts,
        tip_point=g.tip_point,
    )
