"""Tetrahedral meshes: the TetMesh container, quadratic conversion, I/O, checks, generation."""

from softquad.mesh.quadratic import to_tet10
from softquad.mesh.tetmesh import TET10_EDGES, TRI6_EDGES, TetMesh

__all__ = ["TetMesh", "to_tet10", "TET10_EDGES", "TRI6_EDGES"]
