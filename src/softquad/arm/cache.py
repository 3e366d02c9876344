"""On-disk cache of arm meshes: generate once with gmsh, then load a .npz.

Key: SHA-256 of (geometry fields, level sizes, conforming, order, MESH_FORMAT_VERSION, gmsh
version). Folder: ``$SOFTQUAD_CACHE_DIR`` if set, else ``~/.cache/softquad/meshes``. A file that
cannot be read back (truncated, corrupt, wrong key) is regenerated and overwritten. Writes are
atomic (temporary file + rename), so concurrent processes never see half a file.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
import zipfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from softquad.arm.geometry import ArmGeometry
from softquad.arm.meshing import ArmMeshes, MeshSizes, mesh_arm, resolve_level
from softquad.errors import MeshError
from softquad.mesh.tetmesh import TetMesh

#: Bump when meshing.py or gmsh_arm.py changes what it produces for the same inputs.
MESH_FORMAT_VERSION = 1
_MESH_KEYS = ("actuator", "spine", "body")


def cache_dir() -> Path:
    """The cache folder: $SOFTQUAD_CACHE_DIR, or ~/.cache/softquad/meshes."""
    env = os.environ.get("SOFTQUAD_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "softquad" / "meshes"


def mesh_cache_key(
    geometry: ArmGeometry, level: str | MeshSizes, conforming: bool = False, order: int = 1
) -> str:
    """Hex digest identifying one mesh; changes with any input that changes the mesh."""
    import gmsh

    name, sizes = resolve_level(level)
    payload = {
        "geometry": geometry.as_dict(),
        "level": name,
        "sizes": asdict(sizes),
        "conforming": bool(conforming),
        "order": int(order),
        "format": MESH_FORMAT_VERSION,
        "gmsh": gmsh.__version__,
    }
    blob = json.dumps(payload, sort_keys=True, separators=(",", ":")).encode()
    return hashlib.sha256(blob).hexdigest()[:32]


def cached_arm_mesh(
    geometry: ArmGeometry,
    level: str | MeshSizes = "coarse",
    conforming: bool = False,
    order: int = 1,
) -> ArmMeshes:
    """`mesh_arm(...)`, loaded from the disk cache when present, else generated and stored."""
    key = mesh_cache_key(geometry, level, conforming, order)
    path = cache_dir() / f"arm-{key}.npz"
    if path.exists():
        try:
            return load_arm_meshes(path, geometry, expected_key=key)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, MeshError):
            pass  # corrupt or stale: regenerate below
    meshes = mesh_arm(geometry, level, conforming=conforming, order=order)
    with contextlib.suppress(OSError):  # a read-only cache must not stop the simulation
        save_arm_meshes(path, meshes, key)
    return meshes


# ----------------------------------------------------------------------------- .npz format
def save_arm_meshes(path: Path, meshes: ArmMeshes, key: str = "") -> None:
    """Write `meshes` to `path` (.npz) atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {}
    meta: dict[str, Any] = {
        "key": key,
        "format": MESH_FORMAT_VERSION,
        "level": meshes.level,
        "conforming": meshes.conforming,
        "order": meshes.order,
        "counts": dict(meshes.counts),
        "geometry": meshes.geometry.as_dict(),
        "meshes": {},
    }
    for mk in _MESH_KEYS:
        mesh = getattr(meshes, mk)
        if mesh is None:
            continue
        arrays[f"{mk}.points"] = mesh.points
        arrays[f"{mk}.tets"] = mesh.tets
        arrays[f"{mk}.tet_regions"] = mesh.tet_regions
        node_sets = list(mesh.node_sets)
        surfaces = list(mesh.surfaces)
        for i, n in enumerate(node_sets):
            arrays[f"{mk}.ns{i}"] = mesh.node_sets[n]
        for i, n in enumerate(surfaces):
            arrays[f"{mk}.sf{i}"] = mesh.surfaces[n]
        meta["meshes"][mk] = {
            "region_names": dict(mesh.region_names),
            "node_sets": node_sets,
            "surfaces": surfaces,
        }
    arrays["tip_point"] = meshes.tip_point
    arrays["meta"] = np.array(json.dumps(meta))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp.npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load_arm_meshes(
    path: Path, geometry: ArmGeometry | None = None, expected_key: str | None = None
) -> ArmMeshes:
    """Read an .npz written by `save_arm_meshes`; raises MeshError if it is unusable."""
    with np.load(Path(path), allow_pickle=False) as data:
        meta = json.loads(str(data["meta"][()]))
        if expected_key is not None and meta.get("key") != expected_key:
            raise MeshError(f"cache file {path} has key {meta.get('key')!r}, not {expected_key!r}")
        if meta.get("format") != MESH_FORMAT_VERSION:
            raise MeshError(f"cache file {path} has format {meta.get('format')!r}")
        geom = ArmGeometry(**meta["geometry"])
        if geometry is not None and geom != geometry:
            raise MeshError(f"cache file {path} holds a different geometry")
        out: dict[str, TetMesh | None] = dict.fromkeys(_MESH_KEYS)
        for mk, info in meta["meshes"].items():
            out[mk] = TetMesh(
                points=data[f"{mk}.points"],
                tets=data[f"{mk}.tets"],
                tet_regions=data[f"{mk}.tet_regions"],
                region_names=info["region_names"],
                node_sets={n: data[f"{mk}.ns{i}"] for i, n in enumerate(info["node_sets"])},
                surfaces={n: data[f"{mk}.sf{i}"] for i, n in enumerate(info["surfaces"])},
            )
        tip = np.array(data["tip_point"])
    return ArmMeshes(
        geometry=geom,
        level=meta["level"],
        conforming=bool(meta["conforming"]),
        order=int(meta["order"]),
        counts=meta["counts"],
        tip_point=tip,
        **out,
    )
