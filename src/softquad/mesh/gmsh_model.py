"""The gmsh side of softquad: one way to open a gmsh session, one way to read its mesh.

`gmsh_session` gives every mesher (the test-shape generators, the arm) a fresh, quiet,
reproducible gmsh model; `gmsh_model_to_tetmesh` converts the current model's mesh to a
TetMesh through the gmsh API (no file in between).
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from softquad.errors import MeshError
from softquad.mesh.checks import check_mesh, orient_boundary_surfaces
from softquad.mesh.tetmesh import TetMesh

# gmsh numbers the last two tet10 mid nodes (2,3), (1,3); VTK/meshio (1,3), (2,3).
GMSH_TO_VTK_TET10 = np.array([0, 1, 2, 3, 4, 5, 6, 7, 9, 8], dtype=np.int64)
NODE_SET_PREFIX = "node_set:"  # physical names of node sets in files (avoids name clashes)


@contextmanager
def gmsh_session(name: str = "softquad") -> Iterator[Any]:
    """A fresh gmsh model, quiet and reproducible; gmsh is finalized afterwards only if this
    call initialized it (so a caller's own gmsh session survives)."""
    import gmsh

    owner = not gmsh.isInitialized()
    if owner:
        saved = _python_signal_handlers()
        gmsh.initialize(readConfigFiles=False, interruptible=False)
        _reinstall(saved)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add(name)
    # Older gmsh has no such option; its meshes are still deterministic per run.
    with contextlib.suppress(Exception):
        gmsh.option.setNumber("Mesh.RandomSeed", 1)
    try:
        yield gmsh
    finally:
        gmsh.model.remove()
        if owner:
            gmsh.finalize()
            _reinstall(saved)


# gmsh's initialize installs its own handlers for these signals and its finalize resets them to
# SIG_DFL, behind Python's back: signal.getsignal still says SIGPIPE is ignored, but the process
# now dies of the first write to a closed pipe or socket (CI's pytest died with status 141 that
# way, some tests after a gmsh mesh, when a Ray test had left a closed socket behind).
_GMSH_SIGNALS = tuple(
    getattr(signal, name)
    for name in (
        "SIGBUS",
        "SIGFPE",
        "SIGHUP",
        "SIGILL",
        "SIGPIPE",
        "SIGQUIT",
        "SIGSEGV",
        "SIGSYS",
        "SIGTERM",
        "SIGTRAP",
        "SIGURG",
        "SIGXFSZ",
        "SIGINT",
    )
    if hasattr(signal, name)
)


def _python_signal_handlers() -> dict[int, Any]:
    """The handlers Python has installed (SIG_IGN for SIGPIPE and SIGXFSZ at start-up, a
    user's SIGTERM handler...); SIG_DFL and handlers set outside Python (None) are left out."""
    out = {}
    for sig in _GMSH_SIGNALS:
        handler = signal.getsignal(sig)
        if handler is not None and handler != signal.SIG_DFL:
            out[sig] = handler
    return out


def _reinstall(saved: dict[int, Any]) -> None:
    """Put Python's handlers back at the OS level (only the main thread may set them)."""
    with contextlib.suppress(ValueError):  # not the main thread: nothing can be done there
        for sig, handler in saved.items():
            signal.signal(sig, handler)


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
            node_sets[name.removeprefix(NODE_SET_PREFIX)] = row_of_tag[np.concatenate(tags)]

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
