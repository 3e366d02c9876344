"""Tests of softquad.viz: VTU/PVD export, the time-series figures and the arm renderings."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from softquad.viz import (
    PAPER_FIG5_REFERENCE_M,
    boundary_triangles,
    plot_cavity_volumes,
    plot_error,
    plot_pressures,
    plot_pressures_quadrants,
    plot_tip_displacement,
    plot_tip_trajectories,
    render_arm,
    render_arm_views,
)
from softquad.viz.vtk_export import PvdWriter, read_pvd, write_surface_vtu, write_vtu

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

UNIT_TET_POINTS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
UNIT_TET = np.array([[0, 1, 2, 3]])


def _box_mesh(nx=6, ny=2, nz=2, size=(0.1, 0.02, 0.02)):
    """A structured box of positively oriented tets (6 per hex), x along the 'arm'."""
    gx, gy, gz = (np.linspace(0, s, n + 1) for s, n in zip(size, (nx, ny, nz), strict=True))
    X, Y, Z = np.meshgrid(gx, gy, gz, indexing="ij")
    pts = np.column_stack([X.ravel(), Y.ravel(), Z.ravel()])

    def nid(i, j, k):
        return (i * (ny + 1) + j) * (nz + 1) + k

    tets = []
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                c = [nid(i + a, j + b, k + d) for a, b, d in np.ndindex(2, 2, 2)]
                # hex corners c[abd]; Kuhn split along the main diagonal 0 -> 7
                for p in ((4, 6, 7), (4, 5, 7), (2, 6, 7), (2, 3, 7), (1, 3, 7), (1, 5, 7)):
                    tets.append([c[0], c[p[0]], c[p[1]], c[p[2]]])
    tets = np.array(tets)
    x = pts[tets]
    d = x[:, 1:] - x[:, :1]
    vol = np.einsum("ij,ij->i", d[:, 0], np.cross(d[:, 1], d[:, 2]))
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    return pts, tets


def _enclosed_volume(points, tri):
    v = points[tri]
    return np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0


def _bend(points, amp=0.01):
    """Bend the box in y (tip deflection `amp` m), like a lateral cavity actuation."""
    out = points.copy()
    s = points[:, 0] / points[:, 0].max()
    out[:, 1] += amp * s**2
    out[:, 0] -= 0.2 * amp * s**3
    return out


def _assert_png(path, fig, *units):
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > 1024
    labels = []
    for ax in fig.axes:
        labels += [ax.get_xlabel(), ax.get_ylabel()]
        if hasattr(ax, "get_zlabel"):
            labels.append(ax.get_zlabel())
    text = " ".join(labels)
    for u in units:
        assert f"({u}" in text, f"no axis label with unit {u!r} in {labels}"
    # every non-empty data-axis label has a unit in parentheses
    for ax in fig.axes:
        if ax.get_label() == "<colorbar>":
            continue
        for lab in (ax.get_xlabel(), ax.get_ylabel()):
            assert "(" in lab and ")" in lab, f"axis label {lab!r} has no unit"


# ----------------------------------------------------------------------------- PVD / VTU
def _write_steps(writer, pts, tets, times, start=0):
    written = []
    for i, t in enumerate(times, start=start):
        x = pts + 0.001 * i * np.array([0.0, 1.0, 0.5])
        p = np.array([1.0, 2.0, 3.0, 4.0]) * 1000 * (i + 1)
        writer.write(
            t,
            x,
            tets,
            point_data={"velocity_m_per_s": np.full((len(pts), 3), float(i))},
            cell_data={
                "region": np.arange(len(tets)) % 2,
                "cavity_pressure_pa": np.full(len(tets), p[0]),
            },
            field_data={"cavity_pressures_pa": p},
        )
        written.append((t, x, p))
    return written


def test_pvd_series_roundtrip(tmp_path):
    pts, tets = _box_mesh(2, 1, 1)
    w = PvdWriter(tmp_path / "out", basename="arm", rest_points_m=pts)
    written = _write_steps(w, pts, tets, [0.0, 0.05, 0.1])

    root = ET.parse(tmp_path / "out" / "arm.pvd").getroot()
    assert root.tag == "VTKFile" and root.attrib["type"] == "Collection"
    ds = root.findall("./Collection/DataSet")
    assert len(ds) == 3
    assert [float(d.attrib["timestep"]) for d in ds] == [0.0, 0.05, 0.1]
    assert [d.attrib["file"] for d in ds] == [f"arm_{i:05d}.vtu" for i in range(3)]
    for d in ds:
        assert (tmp_path / "out" / d.attrib["file"]).is_file()

    m = meshio.read(tmp_path / "out" / "arm_00002.vtu")
    t, x, p = written[2]
    np.testing.assert_allclose(m.points, x, rtol=0, atol=1e-15)
    np.testing.assert_allclose(m.point_data["displacement_m"], x - pts, atol=1e-15)
    np.testing.assert_allclose(m.point_data["velocity_m_per_s"], 2.0)
    assert m.cells[0].type == "tetra"
    np.testing.assert_array_equal(m.cells[0].data, tets)
    np.testing.assert_array_equal(m.cell_data["region"][0], np.arange(len(tets)) % 2)
    np.testing.assert_allclose(m.cell_data["cavity_pressure_pa"][0], p[0])
    np.testing.assert_allclose(m.field_data["cavity_pressures_pa"], p)
    np.testing.assert_allclose(m.field_data["time_s"], [0.1])


def test_pvd_resume_and_truncate(tmp_path):
    pts, tets = _box_mesh(1, 1, 1)
    w = PvdWriter(tmp_path, rest_points_m=pts)
    _write_steps(w, pts, tets, [0.0, 0.1, 0.2, 0.3])

    w2 = PvdWriter(tmp_path, resume=True, rest_points_m=pts)
    assert w2.n_steps == 4 and w2.next_index == 4
    # restart from the state saved at t = 0.1: later steps are dropped (and their files)
    assert w2.truncate_after(0.1) == 2
    assert [t for t, _ in read_pvd(tmp_path / "arm.pvd")] == [0.0, 0.1]
    assert not (tmp_path / "arm_00002.vtu").exists()
    assert (tmp_path / "arm_00001.vtu").exists()
    _write_steps(w2, pts, tets, [0.15, 0.25], start=2)
    entries = read_pvd(tmp_path / "arm.pvd")
    assert entries == [
        (0.0, "arm_00000.vtu"),
        (0.1, "arm_00001.vtu"),
        (0.15, "arm_00002.vtu"),
        (0.25, "arm_00003.vtu"),
    ]
    assert all((tmp_path / f).is_file() for _, f in entries)

    # resuming without truncation continues numbering and keeps the earlier entries
    w3 = PvdWriter(tmp_path, resume=True, rest_points_m=pts)
    w3.write(0.5, pts, tets)
    assert [f for _, f in read_pvd(tmp_path / "arm.pvd")][-1] == "arm_00004.vtu"
    assert len(read_pvd(tmp_path / "arm.pvd")) == 5

    # a fresh (non-resuming) writer starts a new collection
    w4 = PvdWriter(tmp_path, rest_points_m=pts)
    w4.write(0.0, pts, tets)
    assert read_pvd(tmp_path / "arm.pvd") == [(0.0, "arm_00000.vtu")]


def test_pvd_writer_errors(tmp_path):
    pts, tets = _box_mesh(1, 1, 1)
    w = PvdWriter(tmp_path)
    with pytest.raises(ValueError, match="displacement_m"):
        w.write(0.0, pts, tets)
    w.write(0.0, pts, tets, point_data={"displacement_m": np.zeros_like(pts)})
    with pytest.raises(ValueError, match="increase"):
        w.write(0.0, pts, tets, point_data={"displacement_m": np.zeros_like(pts)})
    bad = pts.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        w.write(1.0, bad, tets, point_data={"displacement_m": np.zeros_like(pts)})
    with pytest.raises(ValueError, match="rows"):
        w.write(1.0, pts, tets, point_data={"displacement_m": np.zeros_like(pts)},
                cell_data={"region": [1, 2]})  # fmt: skip
    assert read_pvd(tmp_path / "arm.pvd") == [(0.0, "arm_00000.vtu")]


def test_tetra10_and_surface_vtu(tmp_path):
    # a single quadratic tet: corners + mid-edge nodes in VTK order
    edges = [(0, 1), (1, 2), (0, 2), (0, 3), (1, 3), (2, 3)]
    pts = np.vstack([UNIT_TET_POINTS, [UNIT_TET_POINTS[list(e)].mean(axis=0) for e in edges]])
    w = PvdWriter(tmp_path, basename="q", rest_points_m=pts)
    w.write(0.0, pts, np.arange(10)[None, :])
    m = meshio.read(tmp_path / "q_00000.vtu")
    assert m.cells[0].type == "tetra10"

    tri6 = np.array([[0, 1, 2, 4, 5, 6]])
    write_surface_vtu(tmp_path / "s.vtu", pts, tri6, {"displacement_m": np.zeros_like(pts)})
    s = meshio.read(tmp_path / "s.vtu")
    assert s.cells[0].type == "triangle6"
    np.testing.assert_array_equal(s.cells[0].data, tri6)
    write_surface_vtu(tmp_path / "s3.vtu", pts, tri6[:, :3])
    assert meshio.read(tmp_path / "s3.vtu").cells[0].type == "triangle"


def test_background_writer_leaves_the_same_bytes_and_owns_its_arguments(tmp_path):
    """BackgroundPvdWriter (simulate.recorders): the same files, byte for byte, as the writer
    called directly; an array changed by the caller after the call does not reach the file; a
    failed write raises at sync() in the caller's thread with the writer's own message."""
    from softquad.simulate.recorders import BackgroundPvdWriter

    pts, tets = _box_mesh(2, 1, 1)
    _write_steps(
        PvdWriter(tmp_path / "direct", basename="arm", rest_points_m=pts), pts, tets, [0.0, 0.1, 0.2]
    )
    background = BackgroundPvdWriter(PvdWriter(tmp_path / "queued", basename="arm", rest_points_m=pts))
    _write_steps(background, pts, tets, [0.0, 0.1, 0.2])
    x = pts + 1.0
    background.write(0.3, x, tets)
    x[:] = -7.0  # the caller reuses its buffer at once
    background.close()
    assert meshio.read(tmp_path / "queued" / "arm_00003.vtu").points.max() == pytest.approx(pts.max() + 1.0)
    assert [t for t, _ in read_pvd(tmp_path / "queued" / "arm.pvd")] == [0.0, 0.1, 0.2, 0.3]
    for name in ("arm_00000.vtu", "arm_00001.vtu", "arm_00002.vtu"):
        assert (tmp_path / "queued" / name).read_bytes() == (tmp_path / "direct" / name).read_bytes()
    failing = BackgroundPvdWriter(PvdWriter(tmp_path / "bad", basename="arm", rest_points_m=pts))
    failing.write(0.0, pts, tets)
    failing.write(0.0, pts, tets)  # the same time again: PvdWriter refuses it, in the thread
    with pytest.raises(ValueError, match="times must increase"):
        failing.sync()
    assert failing.times.tolist() == [0.0]  # attributes are the wrapped writer's, after a sync
    failing.close()


def test_two_writer_threads_give_the_bytes_of_direct_writes(tmp_path):
    """A scene's solution and visual surfaces have a writer thread each; their files are the
    bytes a direct write gives (the zlib level swap is serialised across threads)."""
    from softquad.simulate.recorders import BackgroundPvdWriter

    rng = np.random.default_rng(3)
    pts = rng.random((4000, 3))
    tets = rng.integers(0, 4000, (12000, 4))
    steps = [pts + 0.01 * k for k in range(4)]
    direct = PvdWriter(tmp_path / "direct", basename="a", rest_points_m=pts)
    for k, x in enumerate(steps):
        direct.write(0.1 * k, x, tets)
    queued = [
        BackgroundPvdWriter(PvdWriter(tmp_path / f"q{i}", basename="a", rest_points_m=pts)) for i in range(2)
    ]
    for k, x in enumerate(steps):
        for w in queued:
            w.write(0.1 * k, x, tets)
    for w in queued:
        w.close()
    for i in range(2):
        for k in range(4):
            name = f"a_{k:05d}.vtu"
            assert (tmp_path / f"q{i}" / name).read_bytes() == (tmp_path / "direct" / name).read_bytes()


def test_vtu_blocks_are_zlib_level_1_and_read_back_exactly(tmp_path):
    """VTU files compress at vtk_export.ZLIB_LEVEL (meshio itself uses zlib's default 6, three
    times slower): the data read back is the data written, the file differs from meshio's own,
    and meshio's module is left as it was."""
    import zlib

    import meshio.vtu._vtu as meshio_vtu

    rng = np.random.default_rng(0)
    pts = rng.random((2000, 3))
    tets = rng.integers(0, 2000, (6000, 4))
    u = rng.random((2000, 3))
    write_vtu(tmp_path / "fast.vtu", pts, tets, {"displacement_m": u})
    assert meshio_vtu.zlib is zlib
    m = meshio.read(tmp_path / "fast.vtu")
    np.testing.assert_array_equal(m.points, pts)
    np.testing.assert_array_equal(m.cells[0].data, tets)
    np.testing.assert_array_equal(m.point_data["displacement_m"], u)
    meshio.write(tmp_path / "meshio.vtu", m, file_format="vtu")
    assert (tmp_path / "fast.vtu").read_bytes() != (tmp_path / "meshio.vtu").read_bytes()


# ----------------------------------------------------------------------------- boundary
def test_boundary_triangles_single_tet():
    tri = boundary_triangles(UNIT_TET)
    assert tri.shape == (4, 3)
    assert {tuple(sorted(f)) for f in tri} == {(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)}
    assert _enclosed_volume(UNIT_TET_POINTS, tri) == pytest.approx(1.0 / 6.0)
    # each face normal points away from the centroid
    c = UNIT_TET_POINTS.mean(axis=0)
    v = UNIT_TET_POINTS[tri]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    assert np.all(np.einsum("ij,ij->i", n, v.mean(axis=1) - c) > 0)
    # a negatively oriented tet is fixed when points are given
    flipped = UNIT_TET[:, [0, 2, 1, 3]]
    assert _enclosed_volume(UNIT_TET_POINTS, boundary_triangles(flipped)) < 0
    tri_f = boundary_triangles(flipped, UNIT_TET_POINTS)
    assert _enclosed_volume(UNIT_TET_POINTS, tri_f) == pytest.approx(1.0 / 6.0)


def test_boundary_triangles_two_tets_and_box():
    pts = np.vstack([UNIT_TET_POINTS, [[1.0, 1.0, 1.0]]])
    tets = np.array([[0, 1, 2, 3], [1, 2, 3, 4]])
    x = pts[tets]
    d = x[:, 1:] - x[:, :1]
    vol = np.einsum("ij,ij->i", d[:, 0], np.cross(d[:, 1], d[:, 2]))
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    tri = boundary_triangles(tets)
    assert tri.shape == (6, 3)
    assert (1, 2, 3) not in {tuple(sorted(f)) for f in tri}
    assert _enclosed_volume(pts, tri) == pytest.approx(abs(vol).sum() / 6.0)

    # structured box: 2*(nx*ny + ny*nz + nx*nz)*2 faces, closed, volume = box volume
    bpts, btets = _box_mesh(4, 2, 3, size=(0.1, 0.02, 0.03))
    btri = boundary_triangles(np.hstack([btets, np.zeros((len(btets), 6), int)]))  # tet10 shape
    assert len(btri) == 2 * 2 * (4 * 2 + 2 * 3 + 4 * 3)
    assert _enclosed_volume(bpts, btri) == pytest.approx(0.1 * 0.02 * 0.03, rel=1e-12)
    assert boundary_triangles(np.zeros((0, 4), int)).shape == (0, 3)


# ----------------------------------------------------------------------------- plots
def test_plot_tip_displacement(tmp_path):
    t = np.linspace(0, 4, 200)
    d = np.column_stack([-0.018 * np.sin(t) ** 2, 0.05 * np.sin(t), 0.001 * t])
    fig = plot_tip_displacement(
        t, d, tmp_path / "tip.png", title="Fig. 5", paper_reference=PAPER_FIG5_REFERENCE_M
    )
    _assert_png(tmp_path / "tip.png", fig, "s", "cm")
    ax = fig.axes[0]
    assert any("paper" in (ln.get_label() or "") for ln in ax.get_lines())
    # 3 components + 2 dashed lines per reference axis, at +-5 cm for Y
    ys = {round(float(ln.get_ydata()[0]), 6) for ln in ax.get_lines()[3:]}
    assert {5.0, -5.0, 1.8, -1.8} <= ys
    with pytest.raises(ValueError):
        plot_tip_displacement(t[:-1], d, tmp_path / "bad.png")


def _quadrant_results():
    t = np.linspace(0, 2, 100)
    out = []
    for q, (sy, sz) in enumerate([(1, 1), (-1, 1), (-1, -1), (1, -1)]):
        r = 1 - np.exp(-3 * t)
        p = np.zeros((len(t), 4))
        p[:, q] = 800.0 * r
        target = np.array([0.0, 0.015 * sy, 0.01 * sz])
        tip = target[None, :] * r[:, None]
        out.append(
            dict(
                label=f"Q{q + 1}",
                time_s=t,
                pressures_pa=p,
                error_m=np.linalg.norm(tip - target, axis=1),
                tip_m=tip + np.array([0.1, 0.0, 0.0]),
                target_m=target + np.array([0.1, 0.0, 0.0]),
            )
        )
    return out


def test_plot_pressures(tmp_path):
    res = _quadrant_results()
    fig = plot_pressures(res[0]["time_s"], res[0]["pressures_pa"], tmp_path / "p.png", "Q1")
    _assert_png(tmp_path / "p.png", fig, "s", "kPa")
    assert [ln.get_label() for ln in fig.axes[0].get_lines()] == ["P1", "P2", "P3", "P4"]
    assert np.max(fig.axes[0].get_lines()[0].get_ydata()) == pytest.approx(0.8, rel=0.01)
    fig = plot_pressures(
        res[0]["time_s"], res[0]["pressures_pa"][:, :2], tmp_path / "p2.png", None, units="Pa",
        labels=["P_left", "P_right"],
    )  # fmt: skip
    _assert_png(tmp_path / "p2.png", fig, "Pa")
    with pytest.raises(ValueError, match="unit"):
        plot_pressures(res[0]["time_s"], res[0]["pressures_pa"], tmp_path / "x.png", "", "psi")

    fig = plot_pressures_quadrants(res, tmp_path / "pq.png", title="Fig. 6")
    _assert_png(tmp_path / "pq.png", fig, "kPa")
    assert len(fig.axes) == 4
    assert [ax.get_title() for ax in fig.axes] == ["(a) Q1", "(b) Q2", "(c) Q3", "(d) Q4"]


def test_plot_error_trajectories_volumes(tmp_path):
    res = _quadrant_results()
    fig = plot_error(res, 0.001, tmp_path / "e.png", title="Fig. 7")
    _assert_png(tmp_path / "e.png", fig, "s", "mm")
    lines = fig.axes[0].get_lines()
    assert len(lines) == 5 and lines[-1].get_linestyle() == "--"
    assert lines[-1].get_ydata()[0] == pytest.approx(1.0)  # 1 mm

    fig = plot_tip_trajectories(res, tmp_path / "traj.png", rest_position_m=[0.1, 0.0, 0.0])
    _assert_png(tmp_path / "traj.png", fig, "cm")
    labels = [ln.get_label() for ln in fig.axes[0].get_lines()]
    assert "rest" in labels and "target" in labels

    t = np.linspace(0, 1, 50)
    vol = 1e-6 * (2.0 + np.outer(t, [1.0, 0.5, 0.2, 0.1]))
    fig = plot_cavity_volumes(t, vol, tmp_path / "v.png")
    _assert_png(tmp_path / "v.png", fig, "s", "mL")
    assert fig.axes[0].get_lines()[0].get_ydata()[0] == pytest.approx(2.0)


def test_render_arm(tmp_path):
    pts, tets = _box_mesh(8, 2, 2)
    tri = boundary_triangles(tets)
    bent = _bend(pts)
    fig = render_arm(
        bent, tri, tmp_path / "arm3d.png", scalars="displacement", title="arm",
        rest_points_m=pts, view=(30, -70),
    )  # fmt: skip
    _assert_png(tmp_path / "arm3d.png", fig, "mm")
    assert fig.axes[0].get_zlabel() == "z (mm)"
    cbar_labels = [ax.get_ylabel() for ax in fig.axes[1:]]
    assert any("mm" in lab for lab in cbar_labels)

    fig = render_arm(bent, tri, tmp_path / "plain.png")
    _assert_png(tmp_path / "plain.png", fig, "mm")

    fig = render_arm_views(
        bent, tri, tmp_path / "views.png", scalars=np.linalg.norm(bent - pts, axis=1) * 1e3,
        scalar_label="|u| (mm)", rest_points_m=pts, title="views",
    )  # fmt: skip
    _assert_png(tmp_path / "views.png", fig, "mm")
    top, side = fig.axes[:2]
    assert (top.get_xlabel(), top.get_ylabel()) == ("x (mm)", "y (mm)")
    assert (side.get_xlabel(), side.get_ylabel()) == ("x (mm)", "z (mm)")
    # the top view's y range covers the 10 mm bending
    assert top.get_ylim()[1] > 0.02e3 + 9.0
    with pytest.raises(ValueError, match="per node"):
        render_arm(bent, tri, tmp_path / "bad.png", scalars=np.ones(3))
