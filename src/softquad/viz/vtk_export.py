"""VTU / PVD export of simulation results for ParaView (via meshio).

A time series is a set of ``<basename>_<index>.vtu`` files (one per written step, the *deformed*
node positions as the points) plus ``<basename>.pvd``, the XML collection that ParaView opens::

    <VTKFile type="Collection" version="0.1">
      <Collection>
        <DataSet timestep="0.01" group="" part="0" file="arm_00000.vtu"/>
        ...

Every file is written to a temporary sibling and renamed into place (softquad.atomic).
The PVD is rewritten after every step, so an interrupted run still leaves a valid
collection of all steps written so far. Files in the PVD are referenced relative to its folder,
so the output folder can be moved. All lengths are in metres, pressures in pascal.
"""

from __future__ import annotations

import contextlib
import re
import threading
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Mapping
from pathlib import Path
from xml.sax.saxutils import escape

import meshio
import meshio.vtu._vtu as meshio_vtu
import numpy as np

from softquad.atomic import atomic_path

__all__ = [
    "PvdWriter",
    "read_pvd",
    "write_pvd",
    "write_surface_vtu",
    "write_vtu",
]

_TET_CELL_TYPES = {4: "tetra", 10: "tetra10"}
_TRI_CELL_TYPES = {3: "triangle", 6: "triangle6"}


# ----------------------------------------------------------------------------- helpers
def _as_points(points) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (n, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points contain NaN or inf; refusing to write a broken VTU file")
    return pts


def _as_cells(cells, n_points: int, types: Mapping[int, str], what: str) -> tuple[str, np.ndarray]:
    c = np.asarray(cells)
    if c.ndim != 2 or c.shape[1] not in types:
        allowed = " or ".join(f"(k, {n})" for n in types)
        raise ValueError(f"{what} must have shape {allowed}, got {c.shape}")
    if not np.issubdtype(c.dtype, np.integer):
        raise ValueError(f"{what} must be integer node indices, got dtype {c.dtype}")
    c = c.astype(np.int64, copy=False)
    if c.size and (c.min() < 0 or c.max() >= n_points):
        raise ValueError(
            f"{what} node indices must lie in [0, {n_points - 1}], found range [{c.min()}, {c.max()}]"
        )
    return types[c.shape[1]], c


def _point_data(point_data: Mapping | None, n: int) -> dict[str, np.ndarray]:
    out = {}
    for name, val in (point_data or {}).items():
        arr = np.asarray(val)
        if arr.shape[:1] != (n,):
            raise ValueError(f"point data {name!r} must have {n} rows (one per node), got {arr.shape}")
        out[str(name)] = arr
    return out


def _cell_data(cell_data: Mapping | None, m: int) -> dict[str, list[np.ndarray]]:
    out = {}
    for name, val in (cell_data or {}).items():
        arr = np.asarray(val)
        if arr.shape[:1] != (m,):
            raise ValueError(f"cell data {name!r} must have {m} rows (one per cell), got {arr.shape}")
        if arr.dtype == np.bool_:
            arr = arr.astype(np.int8)
        out[str(name)] = [arr]
    return out


def _field_data(field_data: Mapping | None) -> dict[str, np.ndarray]:
    out = {}
    for name, val in (field_data or {}).items():
        arr = np.atleast_1d(np.asarray(val, dtype=np.float64))
        out[str(name)] = arr
    return out


def _field_data_xml(field_data: Mapping[str, np.ndarray]) -> str:
    lines = ["<FieldData>"]
    for name, arr in field_data.items():
        vals = " ".join(repr(float(v)) for v in np.ravel(arr))
        lines.append(
            f'<DataArray type="Float64" Name="{escape(name, {chr(34): "&quot;"})}" '
            f'NumberOfTuples="{np.size(arr)}" format="ascii">{vals}</DataArray>'
        )
    lines.append("</FieldData>")
    return "\n".join(lines) + "\n"


#: zlib level of the VTU blocks. meshio compresses at zlib's default (6), which on the 27.7k-tet
#: block of benchmarks/bench_block.py took 60 ms per file against 21 ms at level 1, for a file
#: 1.7 % larger (ad hoc, 2026-12-17): at one VTU per step that was 40 % of a step.
ZLIB_LEVEL = 1


_ZLIB_SWAP = threading.Lock()


class _Zlib:
    """The zlib module as meshio's VTU writer uses it (compress), at ZLIB_LEVEL."""

    @staticmethod
    def compress(data: bytes) -> bytes:
        return zlib.compress(data, ZLIB_LEVEL)


@contextlib.contextmanager
def _fast_zlib():
    """meshio's VTU writer looks zlib up in its module at each call (meshio 5.x,
    meshio/vtu/_vtu.py) and has no level argument: point it at _Zlib while one file is written.
    The lock serialises the writes of several threads (a scene's solution and visual surfaces
    each have a writer thread, simulate.recorders), which would otherwise restore zlib under
    each other and give timing-dependent bytes. Where the module has no zlib (another meshio
    layout), nothing changes."""
    with _ZLIB_SWAP:
        if meshio_vtu.__dict__.get("zlib") is not zlib:
            yield
            return
        meshio_vtu.zlib = _Zlib  # type: ignore[assignment]
        try:
            yield
        finally:
            meshio_vtu.zlib = zlib


def _atomic_meshio_write(path: Path, mesh: meshio.Mesh, field_data=None) -> None:
    """meshio (5.x) does not write VTU field data, so a <FieldData> block (ascii, Float64) is
    inserted into the grid element afterwards; meshio.read and ParaView both read it back."""
    with atomic_path(path) as tmp:
        with _fast_zlib():
            meshio.write(tmp, mesh, file_format="vtu")
        if field_data:
            text = tmp.read_text(encoding="utf-8")
            tag = "<UnstructuredGrid>"
            i = text.find(tag)
            if i < 0:  # pragma: no cover - meshio output format changed
                raise RuntimeError(f"unexpected VTU layout from meshio in {tmp}")
            i += len(tag)
            text = text[:i] + "\n" + _field_data_xml(field_data) + text[i:].lstrip("\n")
            tmp.write_text(text, encoding="utf-8")


# ----------------------------------------------------------------------------- single files
def write_vtu(
    path,
    points_m,
    tets,
    point_data: Mapping[str, np.ndarray] | None = None,
    cell_data: Mapping[str, np.ndarray] | None = None,
    field_data: Mapping[str, float | np.ndarray] | None = None,
) -> Path:
    """Write one tetrahedral VTU file ('tetra' for (m, 4), 'tetra10' for (m, 10) tets, VTK order).

    point_data: name -> (n,) or (n, k) arrays; cell_data: name -> (m,) or (m, k) per-tet arrays;
    field_data: name -> scalar or 1-D array (e.g. the cavity pressures at this time).
    The file is written to a temporary name and then renamed, so it is never half-written.
    """
    return _write_cells(path, points_m, tets, _TET_CELL_TYPES, "tets", point_data, cell_data, field_data)


def write_surface_vtu(
    path,
    points_m,
    triangles,
    point_data: Mapping[str, np.ndarray] | None = None,
    cell_data: Mapping[str, np.ndarray] | None = None,
    field_data: Mapping[str, float | np.ndarray] | None = None,
) -> Path:
    """Write a triangle surface (visual / collision mesh) as VTU: 'triangle' for (k, 3),
    'triangle6' for (k, 6) triangles (corners, then edges (0,1), (1,2), (2,0))."""
    return _write_cells(
        path, points_m, triangles, _TRI_CELL_TYPES, "triangles", point_data, cell_data, field_data
    )


def _write_cells(path, points_m, cells, cell_types, what, point_data, cell_data, field_data):
    path = Path(path)
    pts = _as_points(points_m)
    cell_type, cells = _as_cells(cells, len(pts), cell_types, what)
    mesh = meshio.Mesh(
        pts,
        [(cell_type, cells)],
        point_data=_point_data(point_data, len(pts)),
        cell_data=_cell_data(cell_data, len(cells)),
    )
    _atomic_meshio_write(path, mesh, _field_data(field_data))
    return path


# ----------------------------------------------------------------------------- PVD collection
def _fmt_time(t: float) -> str:
    return repr(float(t))


def write_pvd(path, entries) -> Path:
    """(Re)write a PVD collection atomically. entries: iterable of (time_s, file) with `file`
    relative to the PVD's folder (or absolute)."""
    path = Path(path)
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    coll = ET.SubElement(root, "Collection")
    for t, f in entries:
        ET.SubElement(coll, "DataSet", timestep=_fmt_time(t), group="", part="0", file=str(f))
    ET.indent(root, space="  ")
    with atomic_path(path) as tmp:
        ET.ElementTree(root).write(tmp, encoding="utf-8", xml_declaration=True)
    return path


def read_pvd(path) -> list[tuple[float, str]]:
    """The (time_s, file) entries of a PVD collection, in file order (file as written in it)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ValueError(f"{path} is not a valid PVD (XML) file: {exc}") from exc
    out = []
    for ds in root.iter("DataSet"):
        if "timestep" not in ds.attrib or "file" not in ds.attrib:
            raise ValueError(f"{path}: DataSet without 'timestep' or 'file' attribute: {ds.attrib}")
        out.append((float(ds.attrib["timestep"]), ds.attrib["file"]))
    return out


class PvdWriter:
    """Writes a VTU time series plus its PVD collection, for ParaView.

    >>> w = PvdWriter("out", basename="arm", rest_points_m=mesh.points)
    >>> w.write(t, x_deformed, mesh.tets, cell_data={"region": mesh.tet_regions},
    ...         field_data={"cavity_pressure_pa": p})

    Each `write` creates ``<basename>_<index:05d>.vtu`` and rewrites ``<basename>.pvd``.
    Point data must contain "displacement_m" (n, 3) unless `rest_points_m` was given, in which
    case it is computed as points_m - rest_points_m.

    resume=True: read the existing PVD (if any) and continue after its last entry (numbering
    goes on after the highest index found). Call `truncate_after(t_resume)` to drop the steps
    later than the state the run restarts from. resume=False starts a new collection (an existing
    PVD of the same name is overwritten on the first write; old VTU files are left alone).
    Times must increase strictly from one write to the next.
    """

    def __init__(
        self,
        directory,
        basename: str = "arm",
        *,
        resume: bool = False,
        rest_points_m=None,
        digits: int = 5,
    ) -> None:
        if not basename or any(c in basename for c in "/\\"):
            raise ValueError(f"basename must be a plain file-name stem, got {basename!r}")
        self.directory = Path(directory)
        self.basename = basename
        self.digits = int(digits)
        self.rest_points_m = None if rest_points_m is None else _as_points(rest_points_m).copy()
        self._entries: list[tuple[float, str]] = []
        self._next_index = 0
        self._file_re = re.compile(rf"^{re.escape(basename)}_(\d+)\.vtu$")
        self.directory.mkdir(parents=True, exist_ok=True)
        if resume and self.pvd_path.exists():
            self._entries = read_pvd(self.pvd_path)
            self._next_index = self._index_after(self._entries)

    # ------------------------------------------------------------------ properties
    @property
    def pvd_path(self) -> Path:
        return self.directory / f"{self.basename}.pvd"

    @property
    def entries(self) -> list[tuple[float, str]]:
        """(time_s, vtu file name relative to `directory`) of every step in the collection."""
        return list(self._entries)

    @property
    def times(self) -> np.ndarray:
        return np.array([t for t, _ in self._entries], dtype=np.float64)

    @property
    def n_steps(self) -> int:
        return len(self._entries)

    @property
    def next_index(self) -> int:
        return self._next_index

    def __len__(self) -> int:
        return len(self._entries)

    def _index_after(self, entries) -> int:
        idx = [-1]
        for _, f in entries:
            m = self._file_re.match(Path(f).name)
            if m:
                idx.append(int(m.group(1)))
        return max(idx) + 1

    def vtu_name(self, index: int) -> str:
        return f"{self.basename}_{index:0{self.digits}d}.vtu"

    # ------------------------------------------------------------------ writing
    def write_surface(
        self,
        time_s: float,
        points_m,
        triangles,
        point_data: Mapping[str, np.ndarray] | None = None,
        field_data: Mapping[str, float | np.ndarray] | None = None,
    ) -> Path:
        """Like `write`, for a triangle surface (a mapped visual or collision mesh)."""
        return self.write(time_s, points_m, triangles, point_data, None, field_data, surface=True)

    def write(
        self,
        time_s: float,
        points_m,
        tets,
        point_data: Mapping[str, np.ndarray] | None = None,
        cell_data: Mapping[str, np.ndarray] | None = None,
        field_data: Mapping[str, float | np.ndarray] | None = None,
        surface: bool = False,
    ) -> Path:
        """Write one step (deformed `points_m`) and rewrite the PVD. Returns the VTU path."""
        t = float(time_s)
        if not np.isfinite(t):
            raise ValueError(f"time_s must be finite, got {time_s}")
        if self._entries and t <= self._entries[-1][0]:
            raise ValueError(
                f"time {t} s is not after the last step in {self.pvd_path.name} "
                f"({self._entries[-1][0]} s); times must increase. When resuming, call "
                f"truncate_after(resume_time) first."
            )
        pts = _as_points(points_m)
        pdata = dict(point_data or {})
        if "displacement_m" not in pdata:
            if self.rest_points_m is None:
                raise ValueError(
                    "point_data needs 'displacement_m' (n, 3); pass it, or give the writer "
                    "rest_points_m so that it is computed as points_m - rest_points_m"
                )
            if self.rest_points_m.shape != pts.shape:
                raise ValueError(
                    f"rest_points_m has shape {self.rest_points_m.shape} but points_m has {pts.shape}"
                )
            pdata["displacement_m"] = pts - self.rest_points_m
        disp = np.asarray(pdata["displacement_m"])
        if disp.shape != pts.shape:
            raise ValueError(f"displacement_m must have shape {pts.shape}, got {disp.shape}")
        fdata = dict(field_data or {})
        fdata.setdefault("time_s", t)
        name = self.vtu_name(self._next_index)
        writer = write_surface_vtu if surface else write_vtu
        path = writer(self.directory / name, pts, tets, pdata, cell_data, fdata)
        self._entries.append((t, name))
        self._next_index += 1
        write_pvd(self.pvd_path, self._entries)
        return path

    def truncate_after(self, time_s: float, *, remove_files: bool = True) -> int:
        """Drop the steps with time > time_s from the collection (and delete their VTU files if
        remove_files), rewrite the PVD, and continue numbering after the last kept step.
        Returns the number of steps dropped."""
        t = float(time_s)
        t_cut = t + 1e-12 * max(1.0, abs(t))  # a step written at exactly time_s is kept
        keep = [(ti, f) for ti, f in self._entries if ti <= t_cut]
        dropped = [(ti, f) for ti, f in self._entries if ti > t_cut]
        if remove_files:
            for _, f in dropped:
                p = Path(f) if Path(f).is_absolute() else self.directory / f
                p.unlink(missing_ok=True)
        self._entries = keep
        self._next_index = self._index_after(keep)
        if dropped or self.pvd_path.exists():
            write_pvd(self.pvd_path, self._entries)
        return len(dropped)

    def __repr__(self) -> str:
        return f"PvdWriter({str(self.pvd_path)!r}, {self.n_steps} steps)"
