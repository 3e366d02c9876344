"""Point location in tetrahedral meshes and interpolation weights (barycentric mappings)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from softquad.errors import MeshError
from softquad.fem.shape import tet_shape


def barycentric(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (k, 4) of points (k, 3) in tets with corners (k, 4, 3)."""
    D = np.transpose(corners[:, 1:] - corners[:, :1], (0, 2, 1))  # (k, 3, 3)
    lam = np.linalg.solve(D, (points - corners[:, 0])[..., None])[..., 0]
    return np.column_stack([1.0 - lam.sum(axis=1), lam])


def locate_points(
    mesh_points: np.ndarray,
    tets: np.ndarray,
    query: np.ndarray,
    tolerance: float = 1e-8,
    what: str = "point",
) -> tuple[np.ndarray, np.ndarray]:
    """For each query point: the containing tet and its barycentric coordinates.

    tolerance is relative to the tet size (points on faces are accepted). Raises MeshError for a
    point outside the mesh, naming it.
    """
    query = np.atleast_2d(np.asarray(query, dtype=float))
    corners_all = mesh_points[tets[:, :4]]
    centroids = corners_all.mean(axis=1)
    tree = cKDTree(centroids)
    k = min(32, len(tets))
    _, cand = tree.query(query, k=k)
    cand = cand.reshape(len(query), k)
    found = np.full(len(query), -1, dtype=np.int64)
    bary = np.zeros((len(query), 4))
    best = np.full(len(query), -np.inf)
    for j in range(k):
        t = cand[:, j]
        b = barycentric(query, corners_all[t])
        score = b.min(axis=1)
        better = score > best
        best[better] = score[better]
        found[better] = t[better]
        bary[better] = b[better]
    missing = np.flatnonzero(best < -tolerance)
    for i in missing:  # rare: fall back to an exhaustive search for this point
        b = barycentric(np.repeat(query[i : i + 1], len(tets), axis=0), corners_all)
        t = int(np.argmax(b.min(axis=1)))
        if b[t].min() >= -tolerance:
            found[i], bary[i], best[i] = t, b[t], b[t].min()
    missing = np.flatnonzero(best < -tolerance)
    if len(missing):
        i = missing[0]
        raise MeshError(
            f"{len(missing)} {what}(s) lie outside the mesh, e.g. {query[i].tolist()} m; "
            "give points inside the body (in the mesh's coordinates)"
        )
    return found, bary


def interpolation_weights(
    mesh_points: np.ndarray, tets: np.ndarray, query: np.ndarray, what: str = "point"
) -> tuple[np.ndarray, np.ndarray]:
    """Nodes (k, nn) and shape-function weights (k, nn) interpolating the field at `query`.

    For tet10, the local coordinates are those of the straight-sided corner simplex (exact for
    straight-sided elements, which softquad's to_tet10 produces).
    """
    t, b = locate_points(mesh_points, tets, query, what=what)
    nn = tets.shape[1]
    if nn == 4:
        return tets[t], b
    N, _ = tet_shape(b[:, 1:], 10)
    return tets[t], N
