"""Reading and writing tet meshes (via meshio) and converting the current gmsh model.

Named groups travel as physical groups: 3D groups are regions, 2D groups (triangles) are
surfaces, 0D/1D groups are node sets. In a `.msh` file they are gmsh physical groups; in a
`.vtu` file they are the cell-data arrays "region" (tets), "surface_id" (triangles) and
"node_set_id" (vertex cells) with the names in field data as name -> [id, dim].
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from softquad.errors import MeshError
from softquad.mesh.checks import check_mesh, orient_boundary_surfaces
from softquad.mesh.tetmesh import TetMesh

UNITS = {"m": 1.0, "mm": 1e-3}
# gmsh numbers the last two tet10 mid nodes (2,3), (1,3); VTK/meshio (1,3), (2,3).
GMSH_TO_VTK_TET10 = np.array([0, 1, 2, 3, 4, 5, 6, 7, 9, 8], dtype=np.int64)

_TET_TYPES = {"tetra": 4, "tetra10": 10}
_TRI_TYPES = {"triangle": 3, "triangle6": 6}
_NODE_TYPES = ("vertex", "line", "line3")
_OTHER_VOLUME_TYPES = ("hexahedron", "hexahedron20", "hexahedron27", "wedge", "pyramid")
_REGION_KEYS = ("gmsh:physical", "region", "cell_regions", "CellEntityIds", "medit:ref")
_SURFACE_KEYS = ("gmsh:physical", "surface_id")
_NODE_SET_KEYS = ("gmsh:physical", "node_set_id")
_NODE_SET_PREFIX = "node_set:"  # field-data names of written node sets (avoids name clashes)


def _unit_scale(unit: str) -> float:
    if unit not in UNITS:
        raise MeshError(f"unit must be one of {sorted(UNITS)} (coordinate unit of the file), got {unit!r}")
    return UNITS[unit]


# --------------------------------------------------------------------------------- reading
def _field_names(field_data: dict) -> dict[int, dict[int, str]]:
    """dim -> {tag -> name} from meshio field data (gmsh style name -> [tag, dim])."""
    names: dict[int, dict[int, str]] = {0: {}, 1: {}, 2: {}, 3: {}}
    for name, value in field_data.items():
        value = np.asarray(value).reshape(-1)
        if value.size >= 2 and int(value[1]) in names:
            names[int(value[1])][int(value[0])] = name
        elif value.size >= 1:
            for d in names:  # no dimension given: the name applies to any dimension
                names[d].setdefault(int(value[0]), name)
    return names


def _block_tags(mesh, block: int, keys: tuple[str, ...]) -> np.ndarray | None:
    for key in keys:
        if key in mesh.cell_data:
            if len(mesh.cell_data[key]) != len(mesh.cells):
                raise MeshError(
                    f"cell data {key!r} does not cover every cell block (some gmsh entities "
                    "have no physical group); put every meshed entity in a physical group"
                )
            return np.asarray(mesh.cell_data[key][block]).reshape(-1).astype(np.int64)
    return None


def _collect_blocks(m, report: list[str]):
    names = _field_names(m.field_data or {})
    tet_blocks, tet_tags = [], []
    surfaces: dict[str, list[np.ndarray]] = {}
    node_sets: dict[str, list[np.ndarray]] = {}
    for b, block in enumerate(m.cells):
        data = np.asarray(block.data, dtype=np.int64)
        if block.type in _TET_TYPES:
            tags = _block_tags(m, b, _REGION_KEYS)
            tet_blocks.append(data)
            tet_tags.append(np.zeros(len(data), np.int64) if tags is None else tags)
        elif block.type in _TRI_TYPES:
            tags = _block_tags(m, b, _SURFACE_KEYS)
            if tags is None:
                report.append(f"ignored {len(data)} {block.type} cells without a surface tag")
                continue
            for t in np.unique(tags[tags > 0]):
                name = names[2].get(int(t), f"surface_{t}")
                surfaces.setdefault(name, []).append(data[tags == t])
        elif block.type in _NODE_TYPES:
            tags = _block_tags(m, b, _NODE_SET_KEYS)
            if tags is None:
                continue
            dim = 0 if block.type == "vertex" else 1
            for t in np.unique(tags[tags > 0]):
                name = names[dim].get(int(t), f"nodes_{t}")
                name = name.removeprefix(_NODE_SET_PREFIX)
                node_sets.setdefault(name, []).append(data[tags == t].reshape(-1))
        elif block.type in _OTHER_VOLUME_TYPES:
            raise MeshError(
                f"the mesh has {len(data)} {block.type} cells; softquad needs a tetrahedra-only "
                "mesh (remesh with tetrahedra, e.g. gmsh without recombination)"
            )
    return names, tet_blocks, tet_tags, surfaces, node_sets


def read_mesh(
    path: str | Path,
    unit: str = "m",
    fix_orientation: bool = True,
    return_report: bool = False,
) -> TetMesh | tuple[TetMesh, list[str]]:
    """Read a tet4 or tet10 mesh from any file meshio reads (.msh v2/v4.1, .vtu, .vtk, ...).

    unit: the file's coordinate unit, "m" or "mm"; the mesh is returned in metres.
    Unused nodes are dropped and inverted tets reoriented (unless `fix_orientation` is
    False, then they are an error); with `return_report=True` returns (mesh, list of the
    automatic fixes made).
    """
    import meshio

    scale = _unit_scale(unit)
    p = Path(path).expanduser()
    absolute = p.resolve()
    if not p.is_file():
        hint = "it is a directory" if p.is_dir() else "check the path and the working directory"
        raise MeshError(f"mesh file not found: {absolute} ({hint}; cwd is {Path.cwd()})")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = meshio.read(p)
    except Exception as exc:
        raise MeshError(
            f"could not read mesh file {absolute}: {type(exc).__name__}: {exc}; "
            "use a format meshio reads (.msh, .vtu, .vtk, ...)"
        ) from exc
    report: list[str] = []
    names, tet_blocks, tet_tags, surf_blocks, set_blocks = _collect_blocks(m, report)
    if not tet_blocks:
        found = sorted({f"{c.type} ({len(c.data)})" for c in m.cells}) or ["no cells at all"]
        raise MeshError(
            f"{absolute} contains no tetrahedra (tetra or tetra10 cells); it has: "
            f"{', '.join(found)}; mesh the volume in 3D (e.g. gmsh -3)"
        )
    widths = {b.shape[1] for b in tet_blocks}
    if len(widths) > 1:
        raise MeshError(f"{absolute} mixes 4-node and 10-node tets; use one element order")
    points = np.asarray(m.points, dtype=np.float64)
    if points.shape[1] != 3:
        raise MeshError(f"{absolute} has {points.shape[1]}D points; a tet mesh needs 3D points")
    regions = np.concatenate(tet_tags)
    region_names = {names[3][int(t)]: int(t) for t in np.unique(regions) if int(t) in names[3]}
    mesh = TetMesh(
        points=points * scale,
        tets=np.vstack(tet_blocks),
        tet_regions=regions,
        region_names=region_names,
        node_sets={k: np.concatenate(v) for k, v in set_blocks.items()},
        surfaces={k: np.vstack(v) for k, v in surf_blocks.items()},
    )
    mesh, fixes = check_mesh(mesh, fix_orientation=fix_orientation)
    report.extend(fixes)
    return (mesh, report) if return_report else mesh


# --------------------------------------------------------------------------------- writing
def _groups(mesh: TetMesh) -> list[tuple[int, int, str | None, str, np.ndarray]]:
    """(dim, physical id, name, meshio cell type, cells) for every group to be written."""
    clash = set(mesh.region_names) & set(mesh.surfaces)
    if clash:
        raise MeshError(
            f"region and surface names must differ to be written to a file, both have "
            f"{sorted(clash)}; rename one of them"
        )
    names = {rid: name for name, rid in mesh.region_names.items()}
    groups = []
    for rid in np.unique(mesh.tet_regions):
        cell_type = "tetra10" if mesh.is_quadratic else "tetra"
        groups.append((3, int(rid), names.get(int(rid)), cell_type, mesh.tets[mesh.tet_regions == rid]))
    for i, (name, tri) in enumerate(mesh.surfaces.items()):
        if len(tri):
            groups.append((2, i + 1, name, "triangle6" if tri.shape[1] == 6 else "triangle", tri))
    for i, (name, nodes) in enumerate(mesh.node_sets.items()):
        if len(nodes):
            groups.append((0, i + 1, _NODE_SET_PREFIX + name, "vertex", nodes.reshape(-1, 1)))
    return groups


_GMSH_TYPE = {"tetra": 4, "tetra10": 11, "triangle": 2, "triangle6": 9, "vertex": 15}


def _gmsh_order(cell_type: str, cells: np.ndarray) -> np.ndarray:
    # The tet10 permutation swaps two columns, so it is its own inverse.
    return cells[:, GMSH_TO_VTK_TET10] if cell_type == "tetra10" else cells


def _physical_names_block(groups) -> list[str]:
    named = [(d, t, n) for d, t, n, _, _ in groups if n is not None]
    lines = ["$PhysicalNames", str(len(named))]
    lines += [f'{d} {t} "{n}"' for d, t, n in named]
    return lines + ["$EndPhysicalNames"]


def _write_gmsh(path: Path, mesh: TetMesh, version: str) -> None:
    groups = _groups(mesh)
    lines = ["$MeshFormat", f"{version} 0 8", "$EndMeshFormat", *_physical_names_block(groups)]
    coords = [f"{x!r} {y!r} {z!r}" for x, y, z in mesh.points.tolist()]
    n_cells = sum(len(g[4]) for g in groups)
    if version == "2.2":
        lines += ["$Nodes", str(mesh.n_nodes)]
        lines += [f"{i + 1} {c}" for i, c in enumerate(coords)]
        lines += ["$EndNodes", "$Elements", str(n_cells)]
        tag = 0
        for entity, (_, pid, _, cell_type, cells) in enumerate(groups, start=1):
            head = f"{_GMSH_TYPE[cell_type]} 2 {pid} {entity}"
            for row in (_gmsh_order(cell_type, cells) + 1).tolist():
                tag += 1
                lines.append(f"{tag} {head} " + " ".join(map(str, row)))
        lines.append("$EndElements")
    else:
        # One entity per group, named by its position; all nodes listed on the first volume.
        count = [sum(1 for g in groups if g[0] == d) for d in range(4)]
        lines += ["$Entities", f"{count[0]} 0 {count[2]} {count[3]}"]
        entities = sorted(enumerate(groups, start=1), key=lambda item: item[1][0])
        for entity, (dim, pid, _, _, _) in entities:  # listed by dimension, points first
            box = "0 0 0" if dim == 0 else "0 0 0 0 0 0"
            tail = "" if dim == 0 else " 0"
            lines.append(f"{entity} {box} 1 {pid}{tail}")
        lines += ["$EndEntities", "$Nodes", f"1 {mesh.n_nodes} 1 {mesh.n_nodes}"]
        lines.append(f"3 1 0 {mesh.n_nodes}")
        lines += [str(i + 1) for i in range(mesh.n_nodes)] + coords
        lines += ["$EndNodes", "$Elements", f"{len(groups)} {n_cells} 1 {n_cells}"]
        tag = 0
        for entity, (dim, _, _, cell_type, cells) in enumerate(groups, start=1):
            lines.append(f"{dim} {entity} {_GMSH_TYPE[cell_type]} {len(cells)}")
            for row in (_gmsh_order(cell_type, cells) + 1).tolist():
                tag += 1
                lines.append(f"{tag} " + " ".join(map(str, row)))
        lines.append("$EndElements")
    path.write_text("\n".join(lines) + "\n")


def _write_vtu(path: Path, mesh: TetMesh) -> None:
    import meshio

    groups = _groups(mesh)
    keys = {3: "region", 2: "surface_id", 0: "node_set_id"}
    cell_data = {key: [] for key in keys.values()}
    for dim, pid, _, _, cells in groups:
        for d, key in keys.items():
            cell_data[key].append(np.full(len(cells), pid if d == dim else 0, dtype=np.int64))
    field_data = {n: np.array([t, d]) for d, t, n, _, _ in groups if n is not None}
    out = meshio.Mesh(
        mesh.points,
        [(cell_type, cells) for _, _, _, cell_type, cells in groups],
        cell_data=cell_data,
        field_data=field_data,
    )
    meshio.write(path, out, file_format="vtu")
    _add_vtu_field_data(path, field_data)


def _add_vtu_field_data(path: Path, field_data: dict[str, np.ndarray]) -> None:
    """meshio 5 reads VTU <FieldData> but does not write it: add the group names ourselves."""
    from xml.sax.saxutils import quoteattr

    arrays = "".join(
        f'<DataArray type="Int64" Name={quoteattr(name)} NumberOfTuples="1" '
        f'NumberOfComponents="2" format="ascii">{value[0]} {value[1]}</DataArray>'
        for name, value in field_data.items()
    )
    text = path.read_text()
    anchor = text.index("<Piece")
    path.write_text(f"{text[:anchor]}<FieldData>{arrays}</FieldData>\n{text[anchor:]}")


def write_mesh(path: str | Path, mesh: TetMesh, msh_version: str = "4.1") -> None:
    """Write `mesh` (coordinates in metres) to `.msh` (gmsh ascii, `msh_version` "4.1" or
    "2.2") or `.vtu`, keeping regions, surfaces and node sets, so that `read_mesh` returns
    the same mesh. Empty surfaces and node sets are not written."""
    p = Path(path).expanduser()
    suffix = p.suffix.lower()
    if suffix not in (".msh", ".vtu"):
        raise MeshError(f"write_mesh writes .msh or .vtu files, got {p.name!r}")
    if suffix == ".msh" and msh_version not in ("4.1", "2.2"):
        raise MeshError(f"msh_version must be '4.1' or '2.2', got {msh_version!r}")
    try:
        if suffix == ".vtu":
            _write_vtu(p, mesh)
        else:
            _write_gmsh(p, mesh, msh_version)
    except OSError as exc:
        raise MeshError(f"could not write {p.resolve()}: {exc}") from exc


# ------------------------------------------------------------------------------ gmsh model
def _gmsh_elements(gmsh, dim: int, entity: int) -> list[np.ndarray]:
    """Element node tags of one gmsh entity, one (k, nodes) array per element type."""
    types, _, node_tags = gmsh.model.mesh.getElements(dim, entity)
    out = []
    for etype, tags in zip(types, node_tags, strict=True):
        name, _, _, n_nodes, *_ = gmsh.model.mesh.getElementProperties(etype)
        conn = np.asarray(tags, dtype=np.int64).reshape(-1, n_nodes)
        if dim == 3 and etype not in (4, 11):
            raise MeshError(
                f"gmsh volume {entity} has {len(conn)} '{name}' elements; softquad needs "
                "4- or 10-node tetrahedra only (no recombination, no prisms or hexahedra)"
            )
        if dim == 2 and etype not in (2, 9):
            raise MeshError(
                f"gmsh surface {entity} has {len(conn)} '{name}' elements; surfaces of a tet "
                "mesh must be 3- or 6-node triangles"
            )
        if etype == 11:
            conn = conn[:, GMSH_TO_VTK_TET10]
        out.append(conn)
    return out


def _physical_groups(gmsh, dim: int) -> list[tuple[str, int, list[int]]]:
    groups = []
    for _, tag in gmsh.model.getPhysicalGroups(dim):
        name = gmsh.model.getPhysicalName(dim, tag) or f"{('nodes', 'nodes', 'surface', 'region')[dim]}_{tag}"
        groups.append((name, tag, list(gmsh.model.getEntitiesForPhysicalGroup(dim, tag))))
    return groups


def gmsh_model_to_tetmesh(fix_orientation: bool = True) -> TetMesh:
    """Convert the current gmsh model's mesh (after `gmsh.model.mesh.generate(3)`, order 1 or
    2) to a TetMesh, directly through the gmsh API. Coordinates are taken as metres.

    3D physical groups become regions (id = physical tag; without any 3D group every tet is
    in region 0), 2D groups surfaces (oriented out of the solid where they lie on the
    boundary), 0D/1D groups node sets. Node tags are renumbered 0..n-1 in tag order.
    """
    import gmsh

    if not gmsh.isInitialized():
        raise MeshError("gmsh is not initialized: build and mesh a gmsh model first")
    node_tags, coords, _ = gmsh.model.mesh.getNodes()
    node_tags = np.asarray(node_tags, dtype=np.int64)
    if node_tags.size == 0:
        raise MeshError("the current gmsh model has no mesh; call gmsh.model.mesh.generate(3)")
    order = np.argsort(node_tags)
    row_of_tag = np.full(int(node_tags.max()) + 1, -1, dtype=np.int64)
    row_of_tag[node_tags[order]] = np.arange(len(node_tags))
    points = np.asarray(coords, dtype=np.float64).reshape(-1, 3)[order]

    tet_blocks, regions, region_names = [], [], {}
    groups3 = _physical_groups(gmsh, 3)
    if not groups3:
        groups3 = [("", 0, [tag for _, tag in gmsh.model.getEntities(3)])]
    seen: set[int] = set()
    for name, tag, entities in groups3:
        if name:
            region_names[name] = int(tag)
        for ent in entities:
            if ent in seen:  # an entity in two 3D groups keeps the first
                continue
            seen.add(ent)
            for conn in _gmsh_elements(gmsh, 3, ent):
                tet_blocks.append(row_of_tag[conn])
                regions.append(np.full(len(conn), tag, dtype=np.int64))
    if not tet_blocks:
        raise MeshError(
            "the current gmsh model has no tetrahedra; call gmsh.model.mesh.generate(3) "
            "(and check that the 3D physical groups contain meshed volumes)"
        )
    if len({b.shape[1] for b in tet_blocks}) > 1:
        raise MeshError("the gmsh mesh mixes 4- and 10-node tets; use one element order")

    surfaces = {}
    for name, _, entities in _physical_groups(gmsh, 2):
        tris = [row_of_tag[c] for ent in entities for c in _gmsh_elements(gmsh, 2, ent)]
        surfaces[name] = np.vstack(tris) if tris else np.zeros((0, 3), np.int64)
    node_sets = {}
    for dim in (0, 1):
        for name, _, entities in _physical_groups(gmsh, dim):
            tags = [np.zeros(0, dtype=np.int64)]
            for ent in entities:  # nodes of the group's elements and nodes classified on it
                tags += [np.asarray(t, dtype=np.int64) for t in gmsh.model.mesh.getElements(dim, ent)[2]]
                tags.append(np.asarray(gmsh.model.mesh.getNodes(dim, ent)[0], dtype=np.int64))
            node_sets[name.removeprefix(_NODE_SET_PREFIX)] = row_of_tag[np.concatenate(tags)]

    mesh = TetMesh(
        points=points,
        tets=np.vstack(tet_blocks),
        tet_regions=np.concatenate(regions),
        region_names=region_names,
        node_sets=node_sets,
        surfaces=surfaces,
    )
    mesh, _ = check_mesh(mesh, fix_orientation=fix_orientation)
    mesh, _ = orient_boundary_surfaces(mesh)
    return mesh
