"""Run a scene and write its results as it goes.

Outputs in the run folder (all SI: m, s, Pa, m^3):

* ``probes.csv``    ``time_s,probe,ux_m,uy_m,uz_m``: displacement of every probe, one row per
  probe per output time;
* ``cavities.csv``  ``time_s,cavity,pressure_pa,volume_m3`` (only when there are cavities);
* ``solution.pvd`` + ``solution_NNNNN.vtu``: the deformed mesh with point data
  ``displacement_m`` (and ``velocity_m_s`` for dynamics), for ParaView;
* ``scene.toml``    a copy of the input; ``summary.json`` the run's status and final numbers.

Rows are appended and flushed after every output step and the PVD is rewritten every step, so
an interrupted run keeps everything up to its last step; ``summary.json`` says ``"running"``
until the run ends (``"completed"`` or ``"failed"`` with the error).

Time column: dynamic runs write t = 0 (rest) and then every ``output_every``-th step (and the
last). Static runs write one row per load step k = 1..load_steps with ``time_s = k /
load_steps``, the load factor (a pseudo-time from 0 to 1).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softquad.errors import SoftquadError
from softquad.model.state import Control, State
from softquad.scene.build import BuiltScene, build_model
from softquad.scene.schema import Scene, load_scene
from softquad.solvers.integrators import Simulator
from softquad.solvers.newton import NewtonOptions

__all__ = ["RunResult", "run_scene", "static_pressures"]

PROBE_COLUMNS = ("time_s", "probe", "ux_m", "uy_m", "uz_m")
CAVITY_COLUMNS = ("time_s", "cavity", "pressure_pa", "volume_m3")


@dataclass(frozen=True)
class RunResult:
    """Everything a run wrote, as arrays: times (T,), probe displacements (T, k, 3) m,
    cavity pressures (T, c) Pa and volumes (T, c) m^3, and the summary dict."""

    out_dir: Path
    times: np.ndarray
    probe_names: tuple[str, ...]
    probe_displacements: np.ndarray
    cavity_names: tuple[str, ...]
    cavity_pressures: np.ndarray
    cavity_volumes: np.ndarray
    final_state: State
    summary: dict


def _fmt(x: float) -> str:
    return format(float(x), ".12g")


def static_pressures(built: BuiltScene, load_factor: float) -> np.ndarray:
    """Cavity pressures (Pa) at a static load factor s: a constant `pressure` is scaled by s
    (like gravity and loads); a `times`/`values` schedule is read with s as its time."""
    return np.array(
        [p.pressure * load_factor if p.pressure is not None else p.at(load_factor) for p in built.pressures],
        dtype=float,
    )


class _Recorder:
    """Appends CSV rows and VTU steps as the run goes, flushing after each output."""

    def __init__(self, out: Path, built: BuiltScene, simulator: Simulator):
        from softquad.viz.vtk_export import PvdWriter

        self.out = out
        self.system = simulator.system
        self.mesh = built.mesh
        self.probe_names = self.system.probes.names
        self.cavity_names = tuple(c.name for c in self.system.cavities)
        self.times: list[float] = []
        self.disp: list[np.ndarray] = []
        self.pressures: list[np.ndarray] = []
        self.volumes: list[np.ndarray] = []
        self.probes_csv = (out / "probes.csv").open("w", encoding="utf-8", newline="")
        self.probes_csv.write(",".join(PROBE_COLUMNS) + "\n")
        self.cavities_csv = None
        if self.cavity_names:
            self.cavities_csv = (out / "cavities.csv").open("w", encoding="utf-8", newline="")
            self.cavities_csv.write(",".join(CAVITY_COLUMNS) + "\n")
        self.pvd = PvdWriter(out, basename="solution", rest_points_m=self.system.rest_positions)
        # Mapped visual / collision surfaces, one series each, beside the volume's.
        self.visual_pvds = {
            name: (
                m,
                PvdWriter(out, basename=f"visual_{name}", rest_points_m=m.apply(self.system.rest_positions)),
            )
            for name, m in self.system.mappings.items()
        }

    def record(self, t: float, state: State, pressures: np.ndarray, load_factor: float) -> None:
        u = state.positions - self.system.rest_positions
        d = self.system.probes.displacements(u) if self.probe_names else np.zeros((0, 3))
        v = self.system.cavity_volumes(state.positions)
        for name, row in zip(self.probe_names, d, strict=True):
            self.probes_csv.write(f"{_fmt(t)},{name},{_fmt(row[0])},{_fmt(row[1])},{_fmt(row[2])}\n")
        self.probes_csv.flush()
        if self.cavities_csv is not None:
            for name, p, vol in zip(self.cavity_names, pressures, v, strict=True):
                self.cavities_csv.write(f"{_fmt(t)},{name},{_fmt(p)},{_fmt(vol)}\n")
            self.cavities_csv.flush()
        field = {"load_factor": load_factor}
        for name, p, vol in zip(self.cavity_names, pressures, v, strict=True):
            field[f"pressure_pa:{name}"] = p
            field[f"volume_m3:{name}"] = vol
        point_data = {"displacement_m": u}
        if np.any(state.velocities):
            point_data["velocity_m_s"] = state.velocities
        self.pvd.write(
            t,
            state.positions,
            self.mesh.tets,
            point_data=point_data,
            cell_data={"region": self.mesh.tet_regions},
            field_data=field,
        )
        for mapping, writer in self.visual_pvds.values():
            writer.write_surface(t, mapping.apply(state.positions), mapping.triangles)
        self.times.append(t)
        self.disp.append(d)
        self.pressures.append(np.asarray(pressures, float))
        self.volumes.append(v)

    def close(self) -> None:
        self.probes_csv.close()
        if self.cavities_csv is not None:
            self.cavities_csv.close()


def _write_summary(out: Path, summary: dict) -> None:
    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    tmp.replace(out / "summary.json")


def _final_numbers(rec: _Recorder, system) -> dict:
    if not rec.times:
        return {}
    out = {
        "time_s": rec.times[-1],
        "probes_m": {n: rec.disp[-1][i].tolist() for i, n in enumerate(rec.probe_names)},
    }
    if rec.cavity_names:
        out["cavities"] = {
            n: {
                "pressure_pa": float(rec.pressures[-1][i]),
                "volume_m3": float(rec.volumes[-1][i]),
                "rest_volume_m3": float(system.cavities[i].rest_volume),
            }
            for i, n in enumerate(rec.cavity_names)
        }
    return out


def _run_static(sim, built, rec, bar, stats) -> State:
    n = built.scene.solve.load_steps
    state = sim.system.rest_state()
    for k in range(1, n + 1):
        s = k / n
        p = static_pressures(built, s)
        # Simulator.static scales the control's pressures by the load factor: undo it so that
        # the schedule's value is what is applied.
        state, st = sim.static(Control(p / s, s), load_steps=1, initial=state)
        stats.append(st[0].iterations)
        rec.record(s, state, p, s)
        bar.update(1)
    return state


def _run_dynamic(sim, built, rec, bar, stats) -> State:
    sv = built.scene.solve
    n = sv.n_steps
    state = sim.system.rest_state()
    rec.record(0.0, state, built.cavity_pressures(0.0), 1.0)
    for i in range(1, n + 1):
        t_new = min(i * sv.dt, sv.duration)
        h = t_new - state.time
        p = built.cavity_pressures(t_new)  # implicit: loads at the end of the step
        state, st = sim.step(state, Control(p, 1.0), h, sv.integrator)
        state = State(state.positions, state.velocities, t_new)
        stats.append(st.iterations)
        if i % sv.output_every == 0 or i == n:
            rec.record(t_new, state, p, 1.0)
        bar.update(1)
    return state


def run_scene(
    scene: Scene | str | Path,
    out_dir: str | Path,
    progress: bool = True,
) -> RunResult:
    """Load (if given a path), build and run a scene, writing its outputs into `out_dir`.

    Raises SceneError for a bad scene, ConvergenceError when a solve fails (then
    summary.json has status "failed" and the rows written so far are kept)."""
    from tqdm import tqdm

    import softquad

    scene = scene if isinstance(scene, Scene) else load_scene(scene)
    out = Path(out_dir).expanduser().resolve()
    out.mkdir(parents=True, exist_ok=True)
    (out / "scene.toml").write_text(scene.text, encoding="utf-8")
    t0 = time.perf_counter()
    built = build_model(scene)
    sim = Simulator(built.model, newton=NewtonOptions(rtol=scene.solve.tolerance))
    system = sim.system
    mesh = built.mesh
    summary = {
        "softquad_version": softquad.__version__,
        "scene": str(scene.path),
        "status": "running",
        "kind": scene.solve.kind,
        "integrator": scene.solve.integrator if scene.solve.kind == "dynamic" else None,
        "n_steps": scene.solve.n_steps,
        "steps_completed": 0,
        "mesh": {
            "file": str(scene.mesh.file),
            "unit": scene.mesh.unit,
            "n_nodes": mesh.n_nodes,
            "n_tets": mesh.n_tets,
            "element": "tet10" if mesh.is_quadratic else "tet4",
        },
        "n_dofs_free": int(system.dofmap.n_reduced),
        "total_mass_kg": system.total_mass(),
        "outputs": {
            "probes": "probes.csv",
            "cavities": "cavities.csv" if system.cavities else None,
            "paraview": "solution.pvd",
        },
        "time_column": ("load factor k/load_steps (pseudo-time)" if scene.solve.kind == "static" else "s"),
    }
    _write_summary(out, summary)
    rec = _Recorder(out, built, sim)
    stats: list[int] = []
    runner = _run_static if scene.solve.kind == "static" else _run_dynamic
    unit = "load step" if scene.solve.kind == "static" else "step"
    state = system.rest_state()
    try:
        with tqdm(
            total=scene.solve.n_steps,
            desc=f"softquad {scene.solve.kind}",
            unit=unit,
            disable=not progress,
            leave=False,
        ) as bar:
            state = runner(sim, built, rec, bar, stats)
    except (SoftquadError, KeyboardInterrupt) as exc:
        summary.update(
            status="failed",
            error=f"{type(exc).__name__}: {exc}",
            steps_completed=len(stats),
            newton_iterations=stats,
            wall_s=time.perf_counter() - t0,
            final=_final_numbers(rec, system),
        )
        _write_summary(out, summary)
        raise
    finally:
        rec.close()
    summary.update(
        status="completed",
        steps_completed=len(stats),
        newton_iterations=stats,
        wall_s=time.perf_counter() - t0,
        final=_final_numbers(rec, system),
    )
    _write_summary(out, summary)
    n, k, c = len(rec.times), len(rec.probe_names), len(rec.cavity_names)
    return RunResult(
        out_dir=out,
        times=np.array(rec.times),
        probe_names=rec.probe_names,
        probe_displacements=np.array(rec.disp).reshape(n, k, 3),
        cavity_names=rec.cavity_names,
        cavity_pressures=np.array(rec.pressures).reshape(n, c),
        cavity_volumes=np.array(rec.volumes).reshape(n, c),
        final_state=state,
        summary=summary,
    )
