"""Result plots (the paper's Figs. 4-7) and arm renderings, with matplotlib's Agg backend.

Every function builds a `matplotlib.figure.Figure` directly (no pyplot, so no global state and
no GUI backend), saves it as PNG at 150 dpi to `path` (folders are created) and returns it.
Every axis label carries its unit. Inputs are SI (m, Pa, m^3, s); plots use cm / kPa / mm / mL.
Arm axes: x along the arm, z up.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.collections import PolyCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

__all__ = [
    "DPI",
    "PAPER_FIG5_REFERENCE_M",
    "PRESSURE_UNITS",
    "boundary_triangles",
    "plot_cavity_volumes",
    "plot_error",
    "plot_pressures",
    "plot_pressures_quadrants",
    "plot_tip_displacement",
    "plot_tip_trajectories",
    "render_arm",
    "render_arm_views",
]

DPI = 150
# Paper, Results / Fig. 5: maximum tip displacement magnitudes under the sinusoidal actuation.
PAPER_FIG5_REFERENCE_M = {"X": 0.018, "Y": 0.05}
# unit name -> pascal per unit
PRESSURE_UNITS = {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "bar": 1e5, "mbar": 1e2}
_AXES = ("X", "Y", "Z")
_COMPONENT_COLORS = ("tab:red", "tab:green", "tab:blue")
_CAVITY_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


# ----------------------------------------------------------------------------- helpers
def _new_figure(figsize=(7.0, 4.0)) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path) -> Figure:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, format="png")
    return fig


def _time(time_s, n_expected: int | None = None, what: str = "data") -> np.ndarray:
    t = np.asarray(time_s, dtype=np.float64).ravel()
    if n_expected is not None and len(t) != n_expected:
        raise ValueError(f"time_s has {len(t)} samples but {what} has {n_expected} rows")
    return t


def _series(values, ncols: int | None, name: str) -> np.ndarray:
    a = np.asarray(values, dtype=np.float64)
    if a.ndim == 1 and ncols in (None, 1):
        a = a[:, None]
    if a.ndim != 2 or (ncols is not None and a.shape[1] != ncols):
        want = f"(k, {ncols})" if ncols is not None else "(k, c)"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    return a


def _pa_scale(units: str) -> float:
    if units not in PRESSURE_UNITS:
        raise ValueError(f"unknown pressure unit {units!r}; use one of {sorted(PRESSURE_UNITS)}")
    return PRESSURE_UNITS[units]


def _get(d: Mapping, key: str, i: int):
    if key not in d:
        raise KeyError(f"result #{i} has no key {key!r}; it has {sorted(d)}")
    return d[key]


# ----------------------------------------------------------------------------- Fig. 5
def plot_tip_displacement(
    time_s,
    disp_m,
    path,
    title: str | None = None,
    paper_reference: Mapping[str, float | tuple[float, float]] | None = None,
) -> Figure:
    """Tip displacement X, Y, Z over time in cm (paper Fig. 5).

    paper_reference: axis name ("X"/"Y"/"Z") -> a magnitude in m (drawn as dashed lines at +-value,
    in that component's colour, labelled "paper") or a (low, high) pair in m; e.g.
    `PAPER_FIG5_REFERENCE_M` = {"X": 0.018, "Y": 0.05} (max |dX| = 1.8 cm, |dY| = 5 cm).
    """
    d = _series(disp_m, 3, "disp_m") * 100.0
    t = _time(time_s, len(d), "disp_m")
    fig = _new_figure()
    ax = fig.add_subplot()
    for j in range(3):
        ax.plot(t, d[:, j], color=_COMPONENT_COLORS[j], label=f"Δ{_AXES[j]}")
    for axis, ref in (paper_reference or {}).items():
        key = str(axis).upper()
        if key not in _AXES:
            raise ValueError(f"paper_reference keys must be 'X', 'Y' or 'Z', got {axis!r}")
        color = _COMPONENT_COLORS[_AXES.index(key)]
        if np.ndim(ref) == 0:
            lines = (-abs(float(ref)), abs(float(ref)))
            label = f"paper |Δ{key}| = {abs(float(ref)) * 100:.3g} cm"
        else:
            lines = tuple(float(v) for v in ref)
            label = f"paper Δ{key} range"
        for k, v in enumerate(lines):
            ax.axhline(
                v * 100.0,
                color=color,
                linestyle="--",
                linewidth=1.0,
                alpha=0.8,
                label=label if k == 0 else None,
            )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tip displacement (cm)")
    ax.set_title(title or "Tip displacement")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


# ----------------------------------------------------------------------------- Fig. 6
def _draw_pressures(ax, t, p, units, labels):
    scale = _pa_scale(units)
    if labels is None:
        labels = [f"P{j + 1}" for j in range(p.shape[1])]
    if len(labels) != p.shape[1]:
        raise ValueError(f"{len(labels)} labels for {p.shape[1]} pressure columns")
    for j in range(p.shape[1]):
        ax.plot(t, p[:, j] / scale, color=_CAVITY_COLORS[j % 4], label=labels[j])
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"cavity pressure ({units})")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")


def plot_pressures(
    time_s,
    pressures_pa,
    path,
    title: str | None = None,
    units: str = "kPa",
    labels: Sequence[str] | None = None,
) -> Figure:
    """Cavity pressures over time (paper Fig. 6 style). pressures_pa: (k, c) in Pa (c = 4 for
    P1..P4, or 2 for P_left/P_right with labels=...). units: Pa, kPa, MPa, bar or mbar."""
    p = _series(pressures_pa, None, "pressures_pa")
    t = _time(time_s, len(p), "pressures_pa")
    fig = _new_figure()
    ax = fig.add_subplot()
    _draw_pressures(ax, t, p, units, labels)
    ax.set_title(title or "Cavity pressures")
    return _save(fig, path)


def plot_pressures_quadrants(
    results: Sequence[Mapping],
    path,
    units: str = "kPa",
    title: str | None = None,
    sharey: bool = True,
) -> Figure:
    """2x2 grid of cavity pressures, one panel per quadrant experiment (paper Fig. 6 a-d).
    results: up to 4 dicts with 'label', 'time_s' (k,), 'pressures_pa' (k, 4)."""
    if not 1 <= len(results) <= 4:
        raise ValueError(f"plot_pressures_quadrants takes 1 to 4 results, got {len(results)}")
    fig = _new_figure(figsize=(10.0, 7.0))
    axes = fig.subplots(2, 2, sharey=sharey, squeeze=False).ravel()
    for i, r in enumerate(results):
        p = _series(_get(r, "pressures_pa", i), None, "pressures_pa")
        t = _time(_get(r, "time_s", i), len(p), "pressures_pa")
        _draw_pressures(axes[i], t, p, units, r.get("labels"))
        axes[i].set_title(f"({'abcd'[i]}) {r.get('label', f'Q{i + 1}')}")
    for ax in axes[len(results) :]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title)
    return _save(fig, path)


# ----------------------------------------------------------------------------- Fig. 7
def plot_error(
    results: Sequence[Mapping],
    deadband_m: float | None,
    path,
    title: str | None = None,
) -> Figure:
    """Scalar position error e(t) (eq. 7) of the quadrant experiments on one axis, in mm
    (paper Fig. 7). results: dicts with 'label', 'time_s' (k,), 'error_m' (k,).
    deadband_m: drawn as a dashed horizontal line (None: no line)."""
    fig = _new_figure()
    ax = fig.add_subplot()
    for i, r in enumerate(results):
        e = np.asarray(_get(r, "error_m", i), dtype=np.float64).ravel()
        t = _time(_get(r, "time_s", i), len(e), "error_m")
        ax.plot(t, e * 1e3, color=_CAVITY_COLORS[i % 4], label=str(r.get("label", f"Q{i + 1}")))
    if deadband_m is not None:
        ax.axhline(
            float(deadband_m) * 1e3,
            color="k",
            linestyle="--",
            linewidth=1.0,
            label=f"deadband {float(deadband_m) * 1e3:.3g} mm",
        )
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position error e (mm)")
    ax.set_ylim(bottom=0.0)
    ax.set_title(title or "Position error")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def plot_tip_trajectories(
    results: Sequence[Mapping],
    path,
    rest_position_m=None,
    title: str | None = None,
) -> Figure:
    """Tip trajectories in the y-z plane (cm) of the quadrant experiments, targets marked 'x'.

    results: dicts with 'label', 'tip_m' ((k, 3) x, y, z positions, or (k, 2) y, z) and optional
    'target_m' ((3,) or (2,)). rest_position_m: the undeformed/rest tip position ((3,) or (2,));
    if None, the first sample of the first trajectory is marked as rest.
    """

    def yz(a, name):
        a = np.asarray(a, dtype=np.float64)
        if a.shape[-1] == 3:
            a = a[..., 1:]
        if a.shape[-1] != 2:
            raise ValueError(f"{name} must have 3 (x, y, z) or 2 (y, z) components, got {a.shape}")
        return a * 100.0

    fig = _new_figure(figsize=(6.0, 5.5))
    ax = fig.add_subplot()
    first = None
    for i, r in enumerate(results):
        tip = yz(_get(r, "tip_m", i), "tip_m").reshape(-1, 2)
        if first is None and len(tip):
            first = tip[0]
        color = _CAVITY_COLORS[i % 4]
        ax.plot(tip[:, 0], tip[:, 1], color=color, label=str(r.get("label", f"Q{i + 1}")))
        if len(tip):
            ax.plot(tip[-1, 0], tip[-1, 1], "o", color=color, markersize=4)
        if r.get("target_m") is not None:
            tgt = yz(r["target_m"], "target_m").ravel()
            ax.plot(tgt[0], tgt[1], "x", color=color, markersize=10, markeredgewidth=2)
    rest = yz(rest_position_m, "rest_position_m").ravel() if rest_position_m is not None else first
    if rest is not None:
        ax.plot(rest[0], rest[1], "ks", markersize=6, label="rest")
    ax.plot([], [], "kx", markersize=8, markeredgewidth=2, label="target")
    ax.set_xlabel("tip y (cm)")
    ax.set_ylabel("tip z (cm)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title or "Tip trajectories (y-z)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def plot_cavity_volumes(
    time_s,
    volumes_m3,
    path,
    title: str | None = None,
    labels: Sequence[str] | None = None,
) -> Figure:
    """Cavity volumes over time, in mL (= cm^3). volumes_m3: (k, c) in m^3."""
    v = _series(volumes_m3, None, "volumes_m3") * 1e6
    t = _time(time_s, len(v), "volumes_m3")
    if labels is None:
        labels = [f"V{j + 1}" for j in range(v.shape[1])]
    fig = _new_figure()
    ax = fig.add_subplot()
    for j in range(v.shape[1]):
        ax.plot(t, v[:, j], color=_CAVITY_COLORS[j % 4], label=labels[j])
    ax.set_xlabel("time (s)")
    ax.set_ylabel("cavity volume (mL = cm³)")
    ax.set_title(title or "Cavity volumes")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


# ----------------------------------------------------------------------------- geometry
# Outward faces of a positively oriented tet (corners 0..3).
_TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]], dtype=np.int64)


def boundary_triangles(tets, points=None) -> np.ndarray:
    """Outer boundary faces of a tet mesh: the faces that belong to exactly one tet, corner
    nodes only, as (k, 3) triangles oriented outward (right-hand normal points out of the mesh).

    tets: (m, 4) or (m, 10) (only corners 0..3 are used). Orientation assumes positively oriented
    tets (det[x1-x0, x2-x0, x3-x0] > 0, the TetMesh convention); pass `points` to also handle
    negatively oriented tets (their faces are flipped). Internal cavity walls are boundaries too.
    """
    t = np.asarray(tets)
    if t.ndim != 2 or t.shape[1] not in (4, 10):
        raise ValueError(f"tets must have shape (m, 4) or (m, 10), got {t.shape}")
    t = t[:, :4].astype(np.int64, copy=False)
    if len(t) == 0:
        return np.zeros((0, 3), dtype=np.int64)
    faces = t[:, _TET_FACES]  # (m, 4, 3)
    if points is not None:
        x = np.asarray(points, dtype=np.float64)[t]
        d = x[:, 1:] - x[:, :1]
        vol = np.einsum("ij,ij->i", d[:, 0], np.cross(d[:, 1], d[:, 2]))
        neg = vol < 0
        faces[neg] = faces[neg][:, :, ::-1]
    faces = faces.reshape(-1, 3)
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1]


def _tri_corners(surface_triangles, n_points: int) -> np.ndarray:
    tri = np.asarray(surface_triangles)
    if tri.ndim != 2 or tri.shape[1] not in (3, 6):
        raise ValueError(f"surface_triangles must have shape (k, 3) or (k, 6), got {tri.shape}")
    tri = tri[:, :3].astype(np.int64, copy=False)
    if tri.size and (tri.min() < 0 or tri.max() >= n_points):
        raise ValueError(f"triangle node indices must lie in [0, {n_points - 1}]")
    return tri


def _face_scalars(scalars, points_m, rest_points_m, tri):
    """-> (per-face values or None, colour-bar label)."""
    if scalars is None:
        return None, None
    if isinstance(scalars, str):
        if scalars != "displacement":
            raise ValueError(f"scalars must be an array or 'displacement', got {scalars!r}")
        if rest_points_m is None:
            raise ValueError("scalars='displacement' needs rest_points_m")
        node = np.linalg.norm(points_m - rest_points_m, axis=1) * 1e3
        return node[tri].mean(axis=1), "displacement |u| (mm)"
    s = np.asarray(scalars, dtype=np.float64).ravel()
    if len(s) == len(points_m):
        return s[tri].mean(axis=1), None
    if len(s) == len(tri):
        return s, None
    raise ValueError(
        f"scalars must have one value per node ({len(points_m)}) or per triangle ({len(tri)}), got {len(s)}"
    )


def _subsample(tri: np.ndarray, max_triangles: int | None) -> np.ndarray:
    if max_triangles is None or len(tri) <= max_triangles:
        return tri
    step = int(np.ceil(len(tri) / max_triangles))
    return tri[::step]


def _shade(normals: np.ndarray, light: np.ndarray) -> np.ndarray:
    n = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    return 0.35 + 0.65 * np.abs(n @ light)


def _face_colors(values, shade, cmap, norm, base=(0.62, 0.72, 0.86)):
    if values is None:
        rgb = np.tile(np.asarray(base, dtype=np.float64), (len(shade), 1))
    else:
        rgb = colormaps[cmap](norm(values))[:, :3]
    rgba = np.ones((len(shade), 4))
    rgba[:, :3] = np.clip(rgb * shade[:, None], 0.0, 1.0)
    return rgba


def _norm(values, clim):
    if values is None:
        return None
    lo, hi = (np.nanmin(values), np.nanmax(values)) if clim is None else clim
    if not hi > lo:
        hi = lo + 1.0
    return Normalize(vmin=lo, vmax=hi)


def _surface_inputs(points_m, rest_points_m, surface_triangles):
    """Validated (points, rest points or None, corner triangles) for the arm renderers."""
    x = np.asarray(points_m, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ValueError(f"points_m must have shape (n, 3), got {x.shape}")
    rest = None if rest_points_m is None else np.asarray(rest_points_m, dtype=np.float64)
    if rest is not None and rest.shape != x.shape:
        raise ValueError(f"rest_points_m has shape {rest.shape}, points_m {x.shape}")
    return x, rest, _tri_corners(surface_triangles, len(x))


def render_arm(
    points_m,
    surface_triangles,
    path,
    scalars=None,
    title: str | None = None,
    rest_points_m=None,
    view: tuple[float, float] = (25.0, -60.0),
    scalar_label: str | None = None,
    cmap: str = "viridis",
    clim: tuple[float, float] | None = None,
    max_triangles: int | None = 40000,
    figsize=(8.0, 5.0),
) -> Figure:
    """3-D picture of the (deformed) arm surface: shaded Poly3DCollection, equal aspect, axes in
    mm (x along the arm, z up). view = (elev, azim) in degrees.

    scalars: None (uniform colour), 'displacement' (|points - rest_points| in mm, needs
    rest_points_m), or an array per node (n,) or per triangle (k,) with colour bar label
    `scalar_label` (give the unit, e.g. "|u| (mm)"). rest_points_m: the undeformed surface is
    drawn as a light transparent ghost. More than max_triangles triangles are strided down
    (None: keep all).
    """
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    x, rest, tri_all = _surface_inputs(points_m, rest_points_m, surface_triangles)
    values, auto_label = _face_scalars(scalars, x, rest, tri_all)
    keep = _subsample(np.arange(len(tri_all)), max_triangles)
    tri = tri_all[keep]
    values = None if values is None else values[keep]

    xm = x * 1e3
    v = xm[tri]  # (k, 3, 3)
    normals = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    elev, azim = np.deg2rad(view[0]), np.deg2rad(view[1])
    to_viewer = np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])
    light = to_viewer + np.array([0.0, 0.0, 0.6])
    light /= np.linalg.norm(light)
    norm = _norm(values, clim)
    colors = _face_colors(values, _shade(normals, light), cmap, norm)

    fig = _new_figure(figsize=figsize)
    ax = fig.add_subplot(projection="3d")
    allpts = [xm[np.unique(tri)]] if len(tri) else [xm]
    if rest is not None:
        rm = rest * 1e3
        ghost = Poly3DCollection(rm[tri], facecolors=(0.6, 0.6, 0.6, 0.15), edgecolors="none", linewidths=0)
        ax.add_collection3d(ghost)
        allpts.append(rm[np.unique(tri)] if len(tri) else rm)
    coll = Poly3DCollection(v, facecolors=colors, edgecolors="none", linewidths=0)
    ax.add_collection3d(coll)

    pts = np.concatenate(allpts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = np.maximum(hi - lo, 1e-3 * max(float((hi - lo).max()), 1e-9))
    pad = 0.03 * span
    ax.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
    ax.set_ylim(lo[1] - pad[1], hi[1] + pad[1])
    ax.set_zlim(lo[2] - pad[2], hi[2] + pad[2])
    ax.set_box_aspect(span + 2 * pad)
    ax.view_init(elev=view[0], azim=view[1])
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=5))
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    if values is not None:
        sm = ScalarMappable(norm=norm, cmap=cmap)
        fig.colorbar(sm, ax=ax, shrink=0.7, label=scalar_label or auto_label or "value")
    if title:
        ax.set_title(title)
    return _save(fig, path)


def _draw_projection(ax, xm, tri, values, norm, cmap, a, b, depth_axis, depth_sign, rest_m):
    """Painter's-algorithm projection of the surface onto coordinates (a, b): faces are drawn
    in increasing depth_sign * (their centroid's depth_axis coordinate), nearest to the viewer
    last; shading by the normal's component along depth_axis."""
    if rest_m is not None:
        ax.add_collection(
            PolyCollection(
                rest_m[tri][:, :, [a, b]],
                facecolors=(0.75, 0.75, 0.75, 0.35),
                edgecolors="none",
                linewidths=0,
            )
        )
    v = xm[tri]
    normals = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    light = np.zeros(3)
    light[depth_axis] = 1.0
    colors = _face_colors(values, _shade(normals, light), cmap, norm)
    order = np.argsort(depth_sign * v[:, :, depth_axis].mean(axis=1), kind="stable")
    ax.add_collection(
        PolyCollection(v[order][:, :, [a, b]], facecolors=colors[order], edgecolors="none", linewidths=0)
    )
    used = np.unique(tri)
    pts = xm[used] if rest_m is None else np.concatenate([xm[used], rest_m[used]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.03 * max(float((hi - lo)[[a, b]].max()), 1e-6)
    ax.set_xlim(lo[a] - pad, hi[a] + pad)
    ax.set_ylim(lo[b] - pad, hi[b] + pad)
    ax.set_aspect("equal")
    names = "xyz"
    ax.set_xlabel(f"{names[a]} (mm)")
    ax.set_ylabel(f"{names[b]} (mm)")
    ax.grid(True, alpha=0.25)


def render_arm_views(
    points_m,
    surface_triangles,
    path,
    scalars=None,
    title: str | None = None,
    rest_points_m=None,
    scalar_label: str | None = None,
    cmap: str = "viridis",
    clim: tuple[float, float] | None = None,
    max_triangles: int | None = None,
    figsize=(9.0, 6.5),
) -> Figure:
    """Two 2-D panels of the arm surface, in mm: top view (x-y, looking down -z) and side view
    (x-z, looking along +y). Often more readable than 3-D for bending in y. Same scalars /
    rest_points_m (ghost) / colour options as `render_arm`."""
    x, rest, tri_all = _surface_inputs(points_m, rest_points_m, surface_triangles)
    if len(tri_all) == 0:
        raise ValueError("surface_triangles is empty; nothing to render")
    values, auto_label = _face_scalars(scalars, x, rest, tri_all)
    keep = _subsample(np.arange(len(tri_all)), max_triangles)
    tri = tri_all[keep]
    values = None if values is None else values[keep]
    norm = _norm(values, clim)
    xm = x * 1e3
    rm = None if rest is None else rest * 1e3

    fig = _new_figure(figsize=figsize)
    ax_top, ax_side = fig.subplots(2, 1)
    # top view: viewer above (+z), looking down -z -> highest faces drawn last
    _draw_projection(ax_top, xm, tri, values, norm, cmap, 0, 1, 2, +1.0, rm)
    ax_top.set_title("top view (x-y)")
    # side view: viewer at -y looking along +y -> faces with the smallest y drawn last
    _draw_projection(ax_side, xm, tri, values, norm, cmap, 0, 2, 1, -1.0, rm)
    ax_side.set_title("side view (x-z)")
    if values is not None:
        sm = ScalarMappable(norm=norm, cmap=cmap)
        fig.colorbar(sm, ax=[ax_top, ax_side], shrink=0.8, label=scalar_label or auto_label or "value")
    if title:
        fig.suptitle(title)
    return _save(fig, path)
