"""Tests of mesh generation, I/O and checks (softquad.mesh.generate / io / checks)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from softquad.errors import MeshError
from softquad.mesh import TET10_EDGES, TetMesh, to_tet10
from softquad.mesh.checks import (
    boundary_faces,
    check_closed_surface,
    check_mesh,
    closed_surface_orientation_sign,
    enclosed_volume,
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
from softquad.mesh.gmsh_model import gmsh_session
from softquad.mesh.io import gmsh_model_to_tetmesh, read_mesh, write_mesh

SIZE = (2.0, 1.0, 0.5)
DIV = (4, 3, 2)


def triangle_areas(points, tri):
    x = points[tri[:, :3]]
    return 0.5 * np.linalg.norm(np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), axis=1)


def with_union(mesh: TetMesh, names, union="all") -> TetMesh:
    surfaces = dict(mesh.surfaces)
    surfaces[union] = np.vstack([mesh.surfaces[n] for n in names])
    return mesh.replace(surfaces=surfaces)


def assert_same_mesh(a: TetMesh, b: TetMesh) -> None:
    np.testing.assert_allclose(a.points, b.points, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(a.tets, b.tets)
    np.testing.assert_array_equal(a.tet_regions, b.tet_regions)
    assert dict(a.region_names) == dict(b.region_names)
    assert set(a.surfaces) == set(b.surfaces)
    for name in a.surfaces:
        np.testing.assert_array_equal(a.surfaces[name], b.surfaces[name])
    assert set(a.node_sets) == set(b.node_sets)
    for name in a.node_sets:
        np.testing.assert_array_equal(a.node_sets[name], b.node_sets[name])


def single_tet(inverted=False) -> TetMesh:
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    tet = [[0, 2, 1, 3]] if inverted else [[0, 1, 2, 3]]
    return TetMesh(points=pts, tets=tet)


# ---------------------------------------------------------------------------------- box_mesh
def test_box_mesh_volume_orientation_and_counts():
    m = box_mesh(SIZE, DIV, origin=(1.0, -2.0, 0.5))
    v = m.tet_signed_volumes()
    assert m.n_tets == 6 * 4 * 3 * 2
    assert m.n_nodes == 5 * 4 * 3
    assert np.all(v > 0)
    assert v.sum() == pytest.approx(np.prod(SIZE), rel=1e-13)
    # All Kuhn tets of one hex have equal volume.
    np.testing.assert_allclose(v, np.prod(SIZE) / m.n_tets, rtol=1e-12)
    assert dict(m.region_names) == {"body": 1} and np.all(m.tet_regions == 1)


def test_box_mesh_is_conforming():
    m = box_mesh(SIZE, DIV)
    faces, _ = boundary_faces(m.tets)
    # Conforming: the only faces used once are the 2 triangles per boundary quad.
    nx, ny, nz = DIV
    assert len(faces) == 4 * (nx * ny + ny * nz + nx * nz)


def test_box_mesh_node_sets_and_surfaces():
    origin = np.array([1.0, -2.0, 0.5])
    m = box_mesh(SIZE, DIV, origin=origin)
    lo, hi = origin, origin + SIZE
    areas = {"x": SIZE[1] * SIZE[2], "y": SIZE[0] * SIZE[2], "z": SIZE[0] * SIZE[1]}
    for a, axis in enumerate("xyz"):
        for side, value, sign in (("min", lo[a], -1), ("max", hi[a], 1)):
            name = f"{axis}_{side}"
            expected = np.flatnonzero(np.isclose(m.points[:, a], value, rtol=0, atol=1e-14))
            np.testing.assert_array_equal(m.node_sets[name], expected)
            tri = m.surfaces[name]
            np.testing.assert_array_equal(np.unique(tri), expected)
            assert triangle_areas(m.points, tri).sum() == pytest.approx(areas[axis], rel=1e-13)
            # Outward: the normal of each triangle points along sign * e_axis.
            x = m.points[tri]
            n = np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0])
            assert np.all(sign * n[:, a] > 0)


def test_box_boundary_is_closed_with_box_volume():
    m = with_union(box_mesh(SIZE, DIV), [f"{a}_{s}" for a in "xyz" for s in ("min", "max")])
    check_closed_surface(m, "all")
    assert enclosed_volume(m.points, m.surfaces["all"]) == pytest.approx(np.prod(SIZE), rel=1e-12)
    assert closed_surface_orientation_sign(m.points, m.surfaces["all"]) == 1
    flipped = m.surfaces["all"][:, [0, 2, 1]]
    assert closed_surface_orientation_sign(m.points, flipped) == -1
    # One face alone is open.
    with pytest.raises(MeshError, match="'x_min'.*open"):
        check_closed_surface(m, "x_min")


def test_box_mesh_rejects_bad_arguments():
    with pytest.raises(MeshError, match="size"):
        box_mesh((1.0, -1.0, 1.0), (1, 1, 1))
    with pytest.raises(MeshError, match="divisions"):
        box_mesh((1.0, 1.0, 1.0), (0, 1, 1))


# ------------------------------------------------------------------------------------ I/O
def two_region_box() -> TetMesh:
    m = box_mesh(SIZE, DIV)
    centroid_x = m.points[m.tets].mean(axis=1)[:, 0]
    return m.replace(tet_regions=np.where(centroid_x < 1.0, 1, 2), region_names={"left": 1, "right": 2})


@pytest.mark.parametrize("quadratic", [False, True], ids=["tet4", "tet10"])
@pytest.mark.parametrize("fmt", ["msh41", "msh22", "vtu"])
def test_write_read_round_trip(tmp_path, fmt, quadratic):
    m = two_region_box()
    if quadratic:
        m = to_tet10(m)
    path = tmp_path / ("mesh.vtu" if fmt == "vtu" else "mesh.msh")
    write_mesh(path, m, msh_version="2.2" if fmt == "msh22" else "4.1")
    back, report = read_mesh(path, return_report=True)
    assert report == []
    assert_same_mesh(back, m)


def test_read_mesh_in_millimetres(tmp_path):
    m = box_mesh(SIZE, DIV)
    path = tmp_path / "mm.vtu"
    write_mesh(path, m)
    back = read_mesh(path, unit="mm")
    np.testing.assert_allclose(back.points, m.points * 1e-3)


@pytest.mark.parametrize("unit", [None, "m"], ids=["no-unit", "unit-recorded"])
@pytest.mark.parametrize("version", ["2.2", "4.1"])
def test_written_msh_opens_in_gmsh(tmp_path, version, unit):
    m = to_tet10(two_region_box())
    path = tmp_path / "mesh.msh"
    write_mesh(path, m, msh_version=version, unit=unit)  # gmsh skips the $Comments unit record
    with gmsh_session() as gmsh:
        gmsh.open(str(path))
        back = gmsh_model_to_tetmesh()
    assert_same_mesh(back, m)


def _os_ignores_sigpipe() -> bool:
    """What the kernel does with SIGPIPE for this process (signal.getsignal only says what
    Python last set)."""
    import signal

    with open("/proc/self/status") as status:
        lines = status.readlines()
    for line in lines:
        if line.startswith("SigIgn:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGPIPE - 1) & 1)
    raise AssertionError("no SigIgn line in /proc/self/status")


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux /proc")
def test_a_gmsh_session_leaves_sigpipe_ignored():
    """gmsh's finalize resets SIGPIPE to SIG_DFL behind Python's back; a later write to a closed
    pipe then kills the process (CI's pytest died with status 141). The session puts it back."""
    assert _os_ignores_sigpipe()
    gmsh_box((1.0, 1.0, 1.0), 0.5)
    assert _os_ignores_sigpipe()
    with gmsh_session():
        assert _os_ignores_sigpipe()
    assert _os_ignores_sigpipe()


def test_read_drops_unused_nodes(tmp_path):
    import meshio

    m = box_mesh((1.0, 1.0, 1.0), (1, 1, 1))
    points = np.vstack([[9.0, 9.0, 9.0], m.points])  # node 0 is used by no tet
    meshio.write(tmp_path / "u.vtu", meshio.Mesh(points, [("tetra", m.tets + 1)]))
    back, report = read_mesh(tmp_path / "u.vtu", return_report=True)
    assert back.n_nodes == m.n_nodes
    np.testing.assert_array_equal(back.tets, m.tets)
    assert any("dropped 1 nodes" in r for r in report)


def test_read_missing_file(tmp_path):
    missing = tmp_path / "nope" / "arm.msh"
    with pytest.raises(MeshError, match="not found") as err:
        read_mesh(missing)
    assert str(missing.resolve()) in str(err.value)


def test_read_file_without_tets(tmp_path):
    import meshio

    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0.0]])
    meshio.write(tmp_path / "tri.vtu", meshio.Mesh(pts, [("triangle", [[0, 1, 2]])]))
    with pytest.raises(MeshError, match=r"no tetrahedra.*triangle \(1\)"):
        read_mesh(tmp_path / "tri.vtu")


def test_read_bad_unit(tmp_path):
    # The unit table is softquad.units.LENGTH_UNITS; an unknown unit fails before the file is read.
    with pytest.raises(MeshError, match=r"unit must be one of \['cm', 'dm', 'm', 'mm', 'um'\].*'inch'"):
        read_mesh(tmp_path / "whatever.msh", unit="inch")


def test_write_rejects_unknown_format(tmp_path):
    with pytest.raises(MeshError, match=".msh or .vtu"):
        write_mesh(tmp_path / "m.stl", box_mesh())


# ------------------------------------------------------------------------------- gmsh meshes
def inscribed_ball_radius(points, tri, r):
    """Smallest distance from the centre to the plane of a triangle with corners on the sphere
    of radius r: sqrt(r^2 - R_t^2), R_t the triangle's circumradius. A closed triangulation
    with its corners on the sphere encloses the ball of this radius and lies inside the sphere,
    so its volume is bracketed by 4/3 pi d^3 and 4/3 pi r^3 (up to gmsh's node tolerance)."""
    x = points[tri[:, :3]]
    a = np.linalg.norm(x[:, 1] - x[:, 2], axis=1)
    b = np.linalg.norm(x[:, 2] - x[:, 0], axis=1)
    c = np.linalg.norm(x[:, 0] - x[:, 1], axis=1)
    circumradius = a * b * c / (4.0 * triangle_areas(points, tri))
    return float(np.sqrt(r**2 - circumradius.max() ** 2))


def ball(r):
    return 4.0 / 3.0 * np.pi * r**3


def test_gmsh_sphere_volume_and_cavity():
    ri, ro, h = 0.5, 1.0, 0.2
    m = thick_sphere_mesh(ri, ro, h)
    volume = m.tet_signed_volumes().sum()
    assert np.all(m.tet_signed_volumes() > 0)
    check_closed_surface(m, "inner")
    check_closed_surface(m, "outer")
    di = inscribed_ball_radius(m.points, m.surfaces["inner"], ri)
    do = inscribed_ball_radius(m.points, m.surfaces["outer"], ro)
    # Boundary surfaces point out of the solid, so the cavity wall encloses -V_cavity.
    v_cavity = -enclosed_volume(m.points, m.surfaces["inner"])
    assert ball(di) * (1 - 1e-9) <= v_cavity <= ball(ri) * (1 + 1e-9)
    assert ball(do) - ball(ri) - 1e-9 <= volume <= ball(ro) - ball(di) + 1e-9
    # The chordal error is O(h^2): with h = 0.2 m the shell misses < 2 % and the cavity
    # (radius 0.5 m, so relatively coarser) < 7 %.
    assert volume == pytest.approx(ball(ro) - ball(ri), rel=0.02)
    assert v_cavity == pytest.approx(ball(ri), rel=0.07)
    r = np.linalg.norm(m.points[np.unique(m.surfaces["inner"])], axis=1)
    np.testing.assert_allclose(r, ri, rtol=1e-6)


def test_gmsh_sphere_order2_is_much_closer():
    ri, ro, h = 0.5, 1.0, 0.3
    m = thick_sphere_mesh(ri, ro, h, order=2)
    exact = 4.0 / 3.0 * np.pi * (ro**3 - ri**3)
    assert m.is_quadratic and m.surfaces["inner"].shape[1] == 6
    # Curved (geometry-following) mid nodes: geometric error O(h^3) instead of O(h^2).
    assert tet_volumes(m).sum() == pytest.approx(exact, rel=1e-3)
    r = np.linalg.norm(m.points[np.unique(m.surfaces["outer"])], axis=1)
    np.testing.assert_allclose(r, ro, rtol=1e-6)
    check_closed_surface(m, "inner")
    check_mesh(m, fix_orientation=False)  # tri6 mid nodes match the tets' mid nodes


def test_gmsh_sphere_octant_and_cylinders():
    m = thick_sphere_octant(0.5, 1.0, 0.2)
    assert np.all(m.points >= -1e-12)
    np.testing.assert_allclose(m.points[m.node_sets["x0"], 0], 0.0, atol=1e-12)
    closed = with_union(m, ["inner", "outer", "x0", "y0", "z0"])
    check_closed_surface(closed, "all")
    exact = np.pi / 6.0 * (1.0 - 0.125)
    assert enclosed_volume(m.points, closed.surfaces["all"]) == pytest.approx(exact, rel=0.02)

    c = thick_cylinder_mesh(0.5, 1.0, 2.0, 0.25)
    check_closed_surface(with_union(c, ["inner", "outer", "bottom", "top"]), "all")
    assert c.tet_signed_volumes().sum() == pytest.approx(np.pi * 0.75 * 2.0, rel=0.02)
    q = thick_cylinder_mesh(0.5, 1.0, 2.0, 0.25, quarter=True)
    check_closed_surface(with_union(q, ["inner", "outer", "bottom", "top", "x0", "y0"]), "all")
    np.testing.assert_allclose(q.points[q.node_sets["top"], 2], 2.0, atol=1e-12)


def test_gmsh_box_and_block_with_cavity():
    b = gmsh_box((1.0, 2.0, 0.5), 0.25, order=2)
    assert tet_volumes(b).sum() == pytest.approx(1.0, rel=1e-12)
    assert triangle_areas(b.points, b.surfaces["y_max"]).sum() == pytest.approx(0.5, rel=1e-12)
    np.testing.assert_allclose(b.points[b.node_sets["x_max"], 0], 1.0, atol=1e-12)

    m = block_with_cavity((1.0, 0.8, 0.6), (0.5, 0.4, 0.2), 0.15)
    check_closed_surface(m, "cavity")
    assert -enclosed_volume(m.points, m.surfaces["cavity"]) == pytest.approx(0.04, rel=1e-12)
    assert m.tet_signed_volumes().sum() == pytest.approx(0.48 - 0.04, rel=1e-12)
    np.testing.assert_allclose(m.points[m.node_sets["x_min"], 0], 0.0, atol=1e-12)
    with pytest.raises(MeshError, match="strictly inside"):
        block_with_cavity((1.0, 1.0, 1.0), (1.0, 0.5, 0.5), 0.2)


# ------------------------------------------------------------------------------------ checks
def test_inverted_tet_is_an_error_without_fix():
    with pytest.raises(MeshError, match=r"1 of 1 tets are inverted.*tets \[0\]"):
        check_mesh(single_tet(inverted=True), fix_orientation=False)


def test_inverted_tet4_is_fixed_and_reported():
    fixed, report = check_mesh(single_tet(inverted=True), fix_orientation=True)
    assert report == ["reoriented 1 tets (swapped nodes 1 and 2)"]
    assert np.all(fixed.tet_signed_volumes() > 0)


def test_inverted_tet10_is_fixed_with_consistent_mid_nodes():
    m = to_tet10(box_mesh((1.0, 1.0, 1.0), (2, 1, 1)))
    bad = np.array([0, 3, 7])
    tets = m.tets.copy()
    # Invert by swapping corners 0 and 3 together with their mid nodes:
    # edges (0,1)<->(3,1), (0,2)<->(3,2), (1,2) and (0,3) stay.
    perm = np.array([3, 1, 2, 0, 8, 5, 9, 7, 4, 6])
    tets[bad] = tets[bad][:, perm]
    inverted = m.replace(tets=tets)
    assert np.sum(inverted.tet_signed_volumes() < 0) == 3
    with pytest.raises(MeshError, match="inverted"):
        check_mesh(inverted, fix_orientation=False)
    fixed, report = check_mesh(inverted)
    assert "reoriented 3 tets" in report[0]
    assert np.all(fixed.tet_signed_volumes() > 0)
    x = fixed.points[fixed.tets]
    for e, (a, b) in enumerate(TET10_EDGES):
        np.testing.assert_allclose(x[:, 4 + e], 0.5 * (x[:, a] + x[:, b]), atol=1e-15)


def test_degenerate_tet():
    m = box_mesh((1.0, 1.0, 1.0), (1, 1, 1))
    pts = np.vstack([m.points, [[0.5, 0.5, 0.0]]])  # in the plane of nodes 0, 1, 2
    tets = np.vstack([m.tets, [[0, 1, 2, len(pts) - 1]]])
    with pytest.raises(MeshError, match=r"1 degenerate.*tets \[6\]"):
        check_mesh(TetMesh(points=pts, tets=tets))


def test_unused_node_dropped_and_sets_renumbered():
    m = box_mesh((1.0, 1.0, 1.0), (1, 1, 1))
    pts = np.vstack([[[5.0, 5.0, 5.0]], m.points])
    shifted = TetMesh(
        points=pts,
        tets=m.tets + 1,
        node_sets={"x_min": np.append(m.node_sets["x_min"] + 1, 0)},
        surfaces={"x_min": m.surfaces["x_min"] + 1},
    )
    fixed, report = check_mesh(shifted)
    assert "dropped 1 nodes not used by any tet and renumbered the rest" in report
    assert any("node set 'x_min'" in r for r in report)
    np.testing.assert_array_equal(fixed.points, m.points)
    np.testing.assert_array_equal(fixed.node_sets["x_min"], m.node_sets["x_min"])
    np.testing.assert_array_equal(fixed.surfaces["x_min"], m.surfaces["x_min"])


def test_nan_coordinates():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, np.nan]])
    with pytest.raises(MeshError, match=r"NaN.*nodes \[3\]"):
        check_mesh(TetMesh(points=pts, tets=[[0, 1, 2, 3]]))


def test_out_of_range_sets():
    m = single_tet()
    with pytest.raises(MeshError, match="node set 'probe'"):
        check_mesh(m.replace(node_sets={"probe": [7]}))
    with pytest.raises(MeshError, match="surface 'cav'.*node range"):
        check_mesh(m.replace(surfaces={"cav": [[0, 1, 9]]}))


def test_surface_not_on_mesh():
    m = box_mesh((1.0, 1.0, 1.0), (2, 2, 2))
    tri = np.vstack([m.surfaces["x_min"], [[0, 13, 26]]])  # a cut through the interior
    with pytest.raises(MeshError, match=r"surface 'cavity' triangle 8 \(nodes \[0, 13, 26\]\)"):
        check_mesh(m.replace(surfaces={"cavity": tri}))


def cube_surface() -> TetMesh:
    m = box_mesh((1.0, 1.0, 1.0), (1, 1, 1))
    return with_union(m, [f"{a}_{s}" for a in "xyz" for s in ("min", "max")], union="cavity")


def test_open_surface():
    m = cube_surface()
    opened = m.replace(surfaces={"cavity": m.surfaces["cavity"][1:]})
    with pytest.raises(MeshError, match=r"'cavity' \(11 triangles\) is open: 3 boundary edges"):
        check_closed_surface(opened, "cavity")


def test_non_manifold_surface():
    m = cube_surface()
    tri = m.surfaces["cavity"]
    extra = np.array([[tri[0, 0], tri[0, 1], 7 if 7 not in tri[0] else 6]])
    with pytest.raises(MeshError, match="non-manifold.*shared by more than two"):
        check_closed_surface(m.replace(surfaces={"cavity": np.vstack([tri, extra])}), "cavity")


def test_inconsistent_orientation():
    m = cube_surface()
    tri = m.surfaces["cavity"].copy()
    tri[0] = tri[0, [0, 2, 1]]
    with pytest.raises(MeshError, match="inconsistently oriented.*same direction"):
        check_closed_surface(m.replace(surfaces={"cavity": tri}), "cavity")


def test_empty_and_unknown_surface():
    m = single_tet().replace(surfaces={"cavity": np.zeros((0, 3), dtype=int)})
    with pytest.raises(MeshError, match="'cavity' is empty"):
        check_closed_surface(m, "cavity")
    with pytest.raises(MeshError, match="no surface named 'wall'"):
        check_closed_surface(m, "wall")
