"""Write part.msh for the cantilever_cavity example: a silicone block with a closed cavity.

The block is [0, L] x [0, W] x [0, H] (millimetres, the file's unit: the scene says
unit = "mm"), with a box-shaped interior cavity that sits above the mid-plane, so that
inflating it bends the beam. Physical groups:

* "body"   the tetrahedra (3D)
* "cavity" the six cavity walls, one closed surface (2D)
* "clamp"  the face x = 0 (2D)
* "x_max", "y_min", "y_max", "z_min", "z_max" the other outer faces (2D)

Usage:  python make_mesh.py [--mesh-size 4.0] [--out part.msh]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from softquad.mesh.generate import block_with_cavity
from softquad.mesh.io import write_mesh
from softquad.mesh.tetmesh import TetMesh

HERE = Path(__file__).resolve().parent

#: Block and cavity sizes (mm) and the cavity centre (mm).
LENGTH, WIDTH, HEIGHT = 100.0, 20.0, 20.0
CAVITY = (70.0, 10.0, 6.0)
CAVITY_CENTER = (50.0, 10.0, 13.0)


def make_part(mesh_size: float = 4.0) -> TetMesh:
    """The example's mesh, coordinates in mm, with the x = 0 face renamed "clamp"."""
    mesh = block_with_cavity(
        (LENGTH, WIDTH, HEIGHT), CAVITY, mesh_size, cavity_center=CAVITY_CENTER
    )
    surfaces = {("clamp" if k == "x_min" else k): v for k, v in mesh.surfaces.items()}
    node_sets = {("clamp" if k == "x_min" else k): v for k, v in mesh.node_sets.items()}
    return mesh.replace(surfaces=surfaces, node_sets=node_sets)


def main(argv: list[str] | None = None) -> Path:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--mesh-size", type=float, default=4.0, help="element size (mm), default 4")
    p.add_argument("--out", type=Path, default=HERE / "part.msh", help="output .msh (or .vtu)")
    args = p.parse_args(argv)
    mesh = make_part(args.mesh_size)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_mesh(args.out, mesh)
    print(f"wrote {args.out}: {mesh}")
    return args.out


if __name__ == "__main__":
    main()
