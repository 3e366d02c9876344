"""Run a scene through the one simulation loop and write its results as it goes.

Outputs in the run folder (all SI: m, s, Pa, m^3):

* ``probes.csv``    ``time_s,probe,ux_m,uy_m,uz_m``: displacement of every probe, one row per
  probe per output time;
* ``cavities.csv``  ``time_s,cavity,pressure_pa,volume_m3`` (only when there are cavities);
* ``solution.pvd`` + ``solution_NNNNN.vtu``: the deformed mesh with point data
  ``displacement_m`` (and ``velocity_m_s`` for dynamics), for ParaView;
* ``scene.toml``    a copy of the input; ``summary.json`` the run's status and final numbers.

Rows are appended and flushed after every output step and the PVD is rewritten every step, so
an interrupted run keeps everything up to its last step; ``summary.json`` says ``"running"``
until the run ends (``"completed"``; ``"failed"`` with the error, also for an unexpected
exception; or ``"interrupted"`` on Ctrl-C / SIGTERM), with the wall-clock time it ended.

Resuming (``resume=True``, ``softquad solve --resume DIR``): the run writes ``checkpoint.npz``
(plant and controller states, the Newton iteration log) at every output step through
softquad.simulate.Checkpoint; a resumed run restores it, truncates the files to it and continues,
so its files equal those of an uninterrupted run (tests/test_reliability_solve.py). A fresh run
first removes what an earlier run wrote into the folder (softquad.scene.run_files).

Size: the steps and output are estimated before the run starts, and a run beyond
softquad.simulate.budget's limits (1e6 steps, 20 GB) is refused unless ``force=True``.

Time column: dynamic runs write t = 0 (rest) and then every ``output_every``-th step (and the
last). Static runs write one row per load step k = 1..load_steps with ``time_s = k /
load_steps``, the load factor (a pseudo-time from 0 to 1).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softquad.errors import ConvergenceError
from softquad.files import clean_temporaries, write_json, write_text
from softquad.integrators import INTEGRATORS
from softquad.integrators.static import StaticLoadPath
from softquad.model.state import State
from softquad.plants.fem import FemPlant
from softquad.scene.build import BuiltScene, build_model
from softquad.scene.controllers import scene_controller
from softquad.scene.run_files import (
    CHECKPOINT_NAME,
    clear_owned,
    estimate_scene_run,
    load_run_scene,
    now,
    rows_from_files,
    run_summary,
)
from softquad.scene.schema import load_scene
from softquad.scene.spec import Scene
from softquad.simulate import Checkpoint, CsvRecorder, LoopStatus, PvdRecorder, Schedule, simulate
from softquad.simulate.budget import check_run_size
from softquad.solvers.newton import HOLD_ACROSS_STEPS, NewtonOptions
from softquad.system.system import System

__all__ = ["CAVITY_COLUMNS", "PROBE_COLUMNS", "RunResult", "resume_scene", "run_scene"]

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


class _SceneOutputs:
    """The recorders of a scene run, and the arrays they collected."""

    def __init__(self, out: Path, built: BuiltScene, system: System, static: bool):
        self.system = system
        self.probe_names = system.probes.names
        self.cavity_names = system.cavity_names
        self.tets = np.vstack([t.kinematics.nodes for t in system.elastic_terms])
        self.regions = np.concatenate(
            [np.full(len(t.kinematics.nodes), _region_id(built, t)) for t in system.elastic_terms]
        )
        self.static = static
        self.rows: list[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = []
        initial = not static  # static runs have no row for the unloaded rest state
        self.recorders = [
            CsvRecorder(
                out / "probes.csv",
                PROBE_COLUMNS,
                self._probe_rows,
                built.scene.solve.output_every,
                initial,
                True,
            ),
            PvdRecorder(
                out,
                "solution",
                self._vtu,
                built.scene.solve.output_every,
                initial,
                True,
                system.rest_positions,
                background=True,  # compressed while the next step computes (simulate.recorders)
            ),
        ]
        if self.cavity_names:
            self.recorders.insert(
                1,
                CsvRecorder(
                    out / "cavities.csv",
                    CAVITY_COLUMNS,
                    self._cavity_rows,
                    built.scene.solve.output_every,
                    initial,
                    True,
                ),
            )
        for name, mapping in system.mappings.items():
            self.recorders.append(
                PvdRecorder(
                    out,
                    f"visual_{name}",
                    _surface_writer(mapping),
                    built.scene.solve.output_every,
                    initial,
                    True,
                    mapping.apply(system.rest_positions),
                    background=True,
                )
            )

    def _disp(self, rec) -> np.ndarray:
        return self._disp_of(rec.plant.state.positions)

    def _disp_of(self, positions: np.ndarray) -> np.ndarray:
        u = positions - self.system.rest_positions
        return self.system.probes.displacements(u) if self.probe_names else np.zeros((0, 3))

    def _probe_rows(self, rec) -> list[dict]:
        d = self._disp(rec)
        o = rec.observation
        if not self.rows or self.rows[-1][0] != rec.time_s:
            self.rows.append((rec.time_s, d, o.cavity_pressures_pa.copy(), o.cavity_volumes_m3.copy()))
        return [
            {
                "time_s": _fmt(rec.time_s),
                "probe": n,
                "ux_m": _fmt(r[0]),
                "uy_m": _fmt(r[1]),
                "uz_m": _fmt(r[2]),
            }
            for n, r in zip(self.probe_names, d, strict=True)
        ]

    def _cavity_rows(self, rec) -> list[dict]:
        o = rec.observation
        return [
            {"time_s": _fmt(rec.time_s), "cavity": n, "pressure_pa": _fmt(p), "volume_m3": _fmt(v)}
            for n, p, v in zip(self.cavity_names, o.cavity_pressures_pa, o.cavity_volumes_m3, strict=True)
        ]

    def _vtu(self, rec, writer) -> None:
        state = rec.plant.state
        o = rec.observation
        field = {"load_factor": rec.time_s if self.static else 1.0}
        for name, p, vol in zip(self.cavity_names, o.cavity_pressures_pa, o.cavity_volumes_m3, strict=True):
            field[f"pressure_pa:{name}"] = p
            field[f"volume_m3:{name}"] = vol
        point_data = {"displacement_m": state.positions - self.system.rest_positions}
        if np.any(state.velocities):
            point_data["velocity_m_s"] = state.velocities
        writer.write(
            rec.time_s,
            state.positions,
            self.tets,
            point_data=point_data,
            cell_data={"region": self.regions},
            field_data=field,
        )


def _surface_writer(mapping):
    """The PvdRecorder write function of a mapped visual surface."""

    def write(rec, writer) -> None:
        writer.write_surface(rec.time_s, mapping.apply(rec.plant.state.positions), mapping.triangles)

    return write


def _region_id(built: BuiltScene, term) -> int:
    """Cell data "region" of a block: its region id in its mesh file (0 for "*" over several)."""
    mesh = built.meshes[term.body]
    region = term.name.split(":")[1]
    return int(mesh.region_names[region]) if region in mesh.region_names else int(mesh.tet_regions[0])


def _final_numbers(outputs: _SceneOutputs, plant: FemPlant) -> dict:
    """The state after the last completed step (also of a failed or interrupted run, whose last
    rows on file may be older when output_every > 1), from the plant: exact after a resume."""
    system = outputs.system
    state, o = plant.state, plant.observation
    d = outputs._disp_of(state.positions)
    out = {
        "time_s": float(state.time),
        "probes_m": {n: d[i].tolist() for i, n in enumerate(outputs.probe_names)},
    }
    if outputs.cavity_names:
        out["cavities"] = {
            n: {
                "pressure_pa": float(o.cavity_pressures_pa[i]),
                "volume_m3": float(o.cavity_volumes_m3[i]),
                "rest_volume_m3": float(system.cavities[i].rest_volume),
            }
            for i, n in enumerate(outputs.cavity_names)
        }
    return out


def _integrator(scene: Scene):
    solve = scene.solve
    newton = NewtonOptions(rtol=solve.tolerance)
    if solve.kind == "static":
        return StaticLoadPath(solve.load_steps, newton=newton)
    if solve.integrator == "implicit_euler" and solve.hold_factor:
        # The factorisation held across steps (integrators.implicit_euler), as ImplicitEuler()
        # holds it, with the scene's tolerance.
        newton = NewtonOptions(**{**HOLD_ACROSS_STEPS, "rtol": solve.tolerance})
    return INTEGRATORS[solve.integrator](newton=newton)


class _RunLog:
    """The Newton iterations of every step, kept in the checkpoint (as the loop's stop-condition
    state: it never stops a run) so that a resumed run's summary lists them all."""

    stopped = False

    def __init__(self) -> None:
        self.iterations: list[int] = []

    def __call__(self, record) -> bool:
        self.iterations.append(int(getattr(record.report, "iterations", 0)))
        return False

    def save_state(self) -> dict:
        return {"iterations": np.array(self.iterations, dtype=np.int64)}

    def restore_state(self, saved: dict) -> None:
        self.iterations = [int(i) for i in np.asarray(saved.get("iterations", []), dtype=np.int64)]


def run_scene(
    scene: Scene | str | Path,
    out_dir: str | Path,
    progress: bool = True,
    *,
    resume: bool = False,
    force: bool = False,
) -> RunResult:
    """Load (if given a path), build and run a scene, writing its outputs into `out_dir`.

    resume: continue from out_dir/checkpoint.npz when there is one (else start afresh).
    force: run even beyond the size limits (softquad.simulate.budget).
    Raises SceneError for a bad scene or a run too large, ConvergenceError when a solve fails
    (then summary.json has status "failed" and the rows written so far are kept)."""
    from softquad.progress import progress as progress_display

    scene = scene if isinstance(scene, Scene) else load_scene(scene)
    out = Path(out_dir).expanduser().resolve()
    t0 = time.perf_counter()
    built = build_model(scene)  # bad input fails here, before the folder is touched
    system = System(built.model)
    static = scene.solve.kind == "static"
    outputs_tets = np.vstack([t.kinematics.nodes for t in system.elastic_terms])
    estimate = estimate_scene_run(
        scene, system, len(system.rest_positions), len(outputs_tets), outputs_tets.shape[1]
    )
    check_run_size(
        estimate, force, "a larger dt, a shorter duration or a larger output_every (or fewer load_steps)"
    )
    out.mkdir(parents=True, exist_ok=True)
    clean_temporaries(out)  # what a killed earlier run into this folder left half-written
    checkpoint = Checkpoint(out / CHECKPOINT_NAME, scene.solve.checkpoint_every if not static else 1)
    resuming = resume and checkpoint.exists()
    if not resuming:
        clear_owned(out)  # no stale VTU of an earlier, longer run next to the new PVD
    write_text(out / "scene.toml", scene.text)
    plant = FemPlant(system, _integrator(scene))
    controller = scene_controller(scene, system.probes.names)
    summary = run_summary(scene, built, system, estimate)
    if resuming:
        summary["resumed_from_step"] = checkpoint.load()[0]
    write_json(out / "summary.json", summary)
    outputs = _SceneOutputs(out, built, system, static)
    n = scene.solve.n_steps
    # Dynamic scenes always have dt and duration (run_sections.solve requires them).
    schedule = Schedule(1.0 / n) if static else Schedule(float(scene.solve.dt or 0.0))
    t_end = 1.0 if static else float(scene.solve.duration or 0.0)
    bar = progress_display(
        n, f"softquad {scene.solve.kind}", disable=not progress, unit="load step" if static else "step"
    )
    log = _RunLog()

    def finish(status: str, error: str | None = None) -> None:
        bar.close()
        summary.update(
            status=status,
            ended_at=now(),
            steps_completed=len(log.iterations),
            newton_iterations=log.iterations,
            wall_s=time.perf_counter() - t0,
            final=_final_numbers(outputs, plant),
        )
        if error is not None:
            summary["error"] = error
        if status != "completed":
            summary["resume"] = f"softquad solve --resume {out}"
        write_json(out / "summary.json", summary)

    try:
        traj = simulate(
            plant,
            controller,
            schedule,
            t_end,
            outputs.recorders,
            stop=log,
            checkpoint=checkpoint,
            resume=resuming,
            progress=bar,
        )
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (softquad's CLI raises it for the signal)
        finish("interrupted", "KeyboardInterrupt")
        raise
    except BaseException as exc:  # an unexpected error: the summary must not say "running"
        finish("failed", f"{type(exc).__name__}: {exc}")
        raise
    if traj.status is LoopStatus.FAILED:
        finish("failed", f"ConvergenceError: {traj.message}")
        raise ConvergenceError(traj.message)
    if resuming:
        outputs.rows = rows_from_files(out, outputs)
    finish("completed")
    rows = outputs.rows
    k, c = len(outputs.probe_names), len(outputs.cavity_names)
    return RunResult(
        out_dir=out,
        times=np.array([r[0] for r in rows]),
        probe_names=outputs.probe_names,
        probe_displacements=np.array([r[1] for r in rows]).reshape(len(rows), k, 3),
        cavity_names=outputs.cavity_names,
        cavity_pressures=np.array([r[2] for r in rows]).reshape(len(rows), c),
        cavity_volumes=np.array([r[3] for r in rows]).reshape(len(rows), c),
        final_state=plant.state,
        summary=summary,
    )


def resume_scene(out_dir: str | Path, progress: bool = True, *, force: bool = False) -> RunResult:
    """Continue the scene run in `out_dir` from its checkpoint (`softquad solve --resume DIR`);
    a run that has completed is left as it is and its results are returned from its files."""
    scene, _ = load_run_scene(out_dir)
    return run_scene(scene, out_dir, progress, resume=True, force=force)
