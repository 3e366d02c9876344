"""Tetrahedral meshes: the TetMesh container, quadratic conversion, I/O, checks, generation."""

from softquad.mesh.checks import (
    boundary_faces,
    check_closed_surface,
    check_closed_triangles,
    check_mesh,
    closed_surface_orientation_sign,
    enclosed_volume,
    flip_triangles,
    orient_boundary_surfaces,
    tet_volumes,
)
from softquad.mesh.generate import (
    block_with_cavity,
    box_mesh,
    gmsh_box,
    thick_cylinder_mesh,
    thick_sphere_mesh,
    thick_sphere_octant,
)
from softquad.mesh.io import gmsh_model_to_tetmesh, read_mesh, write_mesh
from softquad.mesh.quadratic import to_tet10
from softquad.mesh.tetmesh import TET10_EDGES, TRI6_EDGES, TetMesh

__all__ = [
    "TetMesh",
    "to_tet10",
    "TET10_EDGES",
    "TRI6_EDGES",
    "read_mesh",
    "write_mesh",
    "gmsh_model_to_tetmesh",
    "check_mesh",
    "check_closed_surface",
    "check_closed_triangles",
    "closed_surface_orientation_sign",
    "enclosed_volume",
    "boundary_faces",
    "flip_triangles",
    "orient_boundary_surfaces",
    "tet_volumes",
    "box_mesh",
    "gmsh_box",
    "thick_sphere_mesh",
    "thick_sphere_octant",
    "thick_cylinder_mesh",
    "block_with_cavity",
]
