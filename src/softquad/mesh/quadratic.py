"""Conversion of 4-node tet meshes to 10-node (quadratic, straight-sided) tet meshes."""

from __future__ import annotations

import numpy as np

from softquad.errors import MeshError
from softquad.mesh.tetmesh import TET10_EDGES, TRI6_EDGES, TetMesh


def to_tet10(mesh: TetMesh) -> TetMesh:
    """Add a node at the midpoint of every edge; surfaces become 6-node triangles.

    Node sets are extended with the mid-edge nodes whose two end nodes are both in the set,
    so a clamp or a probe set keeps its meaning on the quadratic mesh.
    """
    if mesh.is_quadratic:
        return mesh
    tets = mesh.tets
    edges = tets[:, TET10_EDGES].reshape(-1, 2)
    edges_sorted = np.sort(edges, axis=1)
    unique_edges, inverse = np.unique(edges_sorted, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    n0 = mesh.n_nodes
    mid_points = 0.5 * (mesh.points[unique_edges[:, 0]] + mesh.points[unique_edges[:, 1]])
    points = np.vstack([mesh.points, mid_points])
    tets10 = np.hstack([tets, n0 + inverse.reshape(-1, 6)])

    # Edge lookup: (a, b) sorted -> mid node id.
    key_base = np.int64(n0)
    keys = unique_edges[:, 0] * key_base + unique_edges[:, 1]
    order = np.argsort(keys)
    keys_sorted = keys[order]

    def mid_node(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        k = lo * key_base + hi
        pos = np.searchsorted(keys_sorted, k)
        pos = np.clip(pos, 0, len(keys_sorted) - 1)
        found = keys_sorted[pos] == k
        out = np.full(k.shape, -1, dtype=np.int64)
        out[found] = n0 + order[pos[found]]
        return out

    surfaces = {}
    for name, tri in mesh.surfaces.items():
        mids = np.stack([mid_node(tri[:, a], tri[:, b]) for a, b in TRI6_EDGES], axis=1)
        if np.any(mids < 0):
            raise MeshError(
                f"surface {name!r} has triangle edges that are not edges of any tet: "
                "the surface does not lie on the volume mesh"
            )
        surfaces[name] = np.hstack([tri, mids])

    node_sets = {}
    for name, nodes in mesh.node_sets.items():
        member = np.zeros(n0, dtype=bool)
        member[nodes] = True
        both = member[unique_edges[:, 0]] & member[unique_edges[:, 1]]
        node_sets[name] = np.concatenate([nodes, n0 + np.flatnonzero(both)])

    return TetMesh(
        points=points,
        tets=tets10,
        tet_regions=mesh.tet_regions,
        region_names=mesh.region_names,
        node_sets=node_sets,
        surfaces=surfaces,
    )
