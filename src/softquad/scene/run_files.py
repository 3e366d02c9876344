"""The files of a scene run folder: what a run owns, its summary and size estimate, resuming.

A fresh run into a folder first removes what an earlier scene run wrote there (OWNED_NAMES and
the solution / visual VTU series), and nothing else, so no stale VTU of a longer earlier run is
left in the folder next to the new PVD (issue 9). A resumed run keeps them: its recorders
truncate them to the checkpoint.

`load_run_scene(folder)` rebuilds the scene of a run folder from its copy of the scene file
(scene.toml, the file as it ran, --controller overrides included), with relative paths resolved
from the original scene's folder (summary.json records it), and refuses when a mesh file changed
since the run started (summary.json records their SHA-256).
"""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from softquad.errors import SceneError
from softquad.scene.spec import Scene
from softquad.simulate.budget import RunEstimate, csv_row_bytes, vtu_bytes
from softquad.simulate.recorders import read_csv

__all__ = [
    "CHECKPOINT_NAME",
    "OWNED_NAMES",
    "clear_owned",
    "estimate_scene_run",
    "load_run_scene",
    "mesh_fingerprints",
    "now",
    "owned_files",
    "rows_from_files",
    "run_summary",
]

CHECKPOINT_NAME = "checkpoint.npz"
OWNED_NAMES = ("probes.csv", "cavities.csv", "summary.json", "scene.toml", CHECKPOINT_NAME)
_SERIES = re.compile(r"^(solution|visual_.+?)(_\d+\.vtu|\.pvd)$")


def owned_files(folder: Path) -> list[Path]:
    """The files in `folder` that a scene run writes (see the module docstring)."""
    if not folder.is_dir():
        return []
    return sorted(
        p for p in folder.iterdir() if p.is_file() and (p.name in OWNED_NAMES or _SERIES.match(p.name))
    )


def clear_owned(folder: Path) -> list[Path]:
    """Delete what an earlier scene run wrote in `folder`; returns the removed paths."""
    removed = owned_files(folder)
    for p in removed:
        p.unlink(missing_ok=True)
    return removed


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def mesh_fingerprints(scene: Scene) -> dict[str, str]:
    """SHA-256 of every mesh and visual file the scene reads, by absolute path."""
    files = {b.mesh.file for b in scene.bodies} | {v.file for v in scene.visuals}
    return {str(p): _sha256(p) for p in sorted(files)}


def estimate_scene_run(scene: Scene, system, n_nodes: int, n_cells: int, nodes_per_cell: int) -> RunEstimate:
    """Steps and output of a scene run (see softquad.simulate.budget)."""
    solve = scene.solve
    n = solve.n_steps
    every = solve.output_every if solve.kind == "dynamic" else 1
    outputs = n // every + (1 if n % every else 0) + (1 if solve.kind == "dynamic" else 0)
    probes, cavities = len(system.probes.names), len(system.cavity_names)
    rows = outputs * (probes + cavities)
    csv = outputs * (probes * csv_row_bytes(4, "probe") + cavities * csv_row_bytes(3, "cavity"))
    vectors = 2 if solve.kind == "static" else 3  # displacement (and velocity) besides the points
    per_output = vtu_bytes(n_nodes, n_cells, nodes_per_cell, vectors)
    files_per_output = 1
    for mapping in system.mappings.values():
        tri = mapping.triangles
        per_output += vtu_bytes(len(mapping.apply(system.rest_positions)), len(tri), tri.shape[1], 1, 0)
        files_per_output += 1
    # summary.json lists the Newton iterations of every step (a few bytes each).
    return RunEstimate(n, rows, csv + 4 * n, outputs * files_per_output, outputs * per_output)


def load_run_scene(folder: str | Path) -> tuple[Scene, dict]:
    """The scene of the run in `folder` and its summary.json (see the module docstring)."""
    from softquad.scene.schema import parse_scene

    out = Path(folder).expanduser().resolve()
    summary_path, copy = out / "summary.json", out / "scene.toml"
    if not out.is_dir():
        raise SceneError(f"--resume {out}: no such folder. Fix: give the --out folder of an earlier run")
    if not summary_path.is_file() or not copy.is_file():
        raise SceneError(
            f"--resume {out}: no summary.json and scene.toml there, so it is not the folder of a "
            "`softquad solve` run. Fix: give the --out folder of an earlier run, or start one with "
            f"softquad solve SCENE.toml --out {out}"
        )
    try:
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
        origin = Path(summary["scene"])
    except (ValueError, KeyError, TypeError) as exc:
        raise SceneError(
            f"--resume {out}: summary.json is not a softquad run summary ({exc}). Fix: start a new run"
        ) from None
    text = copy.read_text(encoding="utf-8")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(
            f"--resume {out}: its scene.toml does not parse ({exc}). Fix: start a new run"
        ) from None
    scene = parse_scene(doc, origin, text)
    recorded = summary.get("input_sha256", {})
    for path, digest in mesh_fingerprints(scene).items():
        if path in recorded and recorded[path] != digest:
            raise SceneError(
                f"--resume {out}: {path} changed since the run started, so the resumed run would not "
                f"continue the same model. Fix: start a new run (softquad solve {origin} --out DIR)"
            )
    return scene, summary


def now() -> str:
    """UTC wall-clock time, ISO 8601 to the second (summary.json's started_at, ended_at)."""
    return datetime.now(UTC).isoformat(timespec="seconds")


def run_summary(scene: Scene, built, system, estimate: RunEstimate) -> dict:
    """summary.json of a run as it starts (status "running")."""
    import softquad

    static = scene.solve.kind == "static"
    mesh = built.mesh
    return {
        "softquad_version": softquad.__version__,
        "scene": str(scene.path),
        "status": "running",
        "started_at": now(),
        "kind": scene.solve.kind,
        "integrator": scene.solve.integrator if not static else None,
        "hold_factor": (
            scene.solve.hold_factor if scene.solve.integrator == "implicit_euler" and not static else None
        ),
        "controller": scene.controller.kind if scene.controller else "schedule",
        "n_steps": scene.solve.n_steps,
        "steps_completed": 0,
        "mesh": {
            "file": str(scene.mesh.file),
            "unit": scene.mesh.unit,
            "n_nodes": int(sum(m.n_nodes for m in built.meshes.values())),
            "n_tets": int(sum(m.n_tets for m in built.meshes.values())),
            "element": "tet10" if mesh.is_quadratic else "tet4",
        },
        "input_sha256": mesh_fingerprints(scene),
        "bodies": [b.name for b in scene.bodies],
        "n_dofs_free": int(system.dofmap.n_reduced),
        "total_mass_kg": system.total_mass(),
        "estimate": estimate.as_dict(),
        "outputs": {
            "probes": "probes.csv",
            "cavities": "cavities.csv" if system.cavities else None,
            "paraview": "solution.pvd",
        },
        "time_column": ("load factor k/load_steps (pseudo-time)" if static else "s"),
    }


def rows_from_files(out: Path, outputs) -> list:
    """The rows (time, probe displacements, cavity pressures, volumes) of a resumed run, read back
    from its CSV files (12 significant digits); `outputs` is the run's _SceneOutputs."""
    probes = read_csv(out / "probes.csv")
    cav = read_csv(out / "cavities.csv") if outputs.cavity_names else {}
    k, c = len(outputs.probe_names), len(outputs.cavity_names)
    if k:
        times = probes["time_s"][::k]
        disp = np.column_stack([probes["ux_m"], probes["uy_m"], probes["uz_m"]]).reshape(-1, k, 3)
    else:
        times = cav["time_s"][::c] if c else np.zeros(0)
        disp = np.zeros((len(times), 0, 3))
    p = cav["pressure_pa"].reshape(-1, c) if c else np.zeros((len(times), 0))
    v = cav["volume_m3"].reshape(-1, c) if c else np.zeros((len(times), 0))
    return [(float(t), disp[i], p[i], v[i]) for i, t in enumerate(times)]
