"""`softquad reproduce`: the paper's experiments on the default arm, into one run folder.

Stages (each written to disk as it finishes, so `--resume DIR` continues where a run stopped):
gravity equilibrium -> pressure-scale calibration -> (ROM plant: a static check against the
full FEM) -> periodic experiment -> PI experiment in each quadrant -> (pi_reference: that
quadrant again with the full FEM at every control step, and the run's error against it;
softquad.experiments.pi_reference) -> figures and report.md.
The plant is the full FEM (config.plant "fem") or the reduced model ("rom"); with the ROM the
gravity state and the calibration are the ROM's own, so the run is self-consistent.
"""

from __future__ import annotations

import json
import platform
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from softquad.control.pi import PIParams
from softquad.errors import SceneError
from softquad.experiments.arm_plant import ArmOutput, build_arm_plant, full_unknowns, is_rom, output_mesh
from softquad.experiments.calibration import CalibrationResult, calibrate_pressure_scale
from softquad.experiments.config import ExperimentConfig
from softquad.experiments.convergence_stored import run_cases_with_stored
from softquad.experiments.periodic import PeriodicSummary, run_periodic
from softquad.experiments.pi_control import PISummary, run_pi_quadrant
from softquad.experiments.pi_reference_stage import pi_reference_stage
from softquad.experiments.rom_info import describe_plant, rom_check_pressures, rom_static_check
from softquad.experiments.state_io import load_state, save_state
from softquad.files import clean_temporaries, write_json
from softquad.paper import PAPER_MESH_COUNTS, QUADRANT_TARGETS_M, PaperParametersSI, paper_parameters_si
from softquad.simulate.budget import RunEstimate, check_run_size, csv_row_bytes, vtu_bytes


def _log(msg: str, quiet: bool) -> None:
    if not quiet:
        print(msg, flush=True)


def refuse_non_empty(out: Path) -> None:
    """A new run goes into a new or empty folder (an existing run is continued with --resume)."""
    if out.exists() and any(out.iterdir()):
        raise SceneError(
            f"output folder {out} exists and is not empty; choose another --out, or continue "
            f"that run with --resume {out}"
        )


def prepare_run_dir(out: Path, config: ExperimentConfig, resume: bool) -> ExperimentConfig:
    out = Path(out)
    cfg_path = out / "config.json"
    if resume:
        if not cfg_path.exists():
            raise SceneError(
                f"--resume {out}: no config.json there; it is not a softquad run folder "
                "(start a new run with --out DIR)"
            )
        return ExperimentConfig.load(cfg_path)
    refuse_non_empty(out)
    out.mkdir(parents=True, exist_ok=True)
    config.save(cfg_path)
    return config


def pi_params(pa_per_value: float) -> tuple[PIParams, PaperParametersSI]:
    """The paper's PI parameters in SI for a pressure scale (Pa per scene value)."""
    si = paper_parameters_si(dt_scene=1e3 / pa_per_value)
    return PIParams.from_paper(si), si


#: The nominal SOFA reading (dt = 10 ms: 1e5 Pa per scene value) sets the ROM's PI step count
#: in the run estimate when the scale is still to be calibrated (calibrated scales are lower,
#: so their control steps are longer and fewer).
_NOMINAL_PA_PER_VALUE = 1e5


def run_estimate(config: ExperimentConfig, plant, stages) -> RunEstimate:
    """Plant steps and output of the periodic and PI stages, before they run (softquad.simulate.
    budget): periodic, periods / f / dt steps with a CSV row each and a VTU every vtu_every_s;
    PI, about max_time / pi_fem_dt FEM steps per quadrant (the controller's own steps in between
    are cheap) with a row each and a VTU every 10 vtu_every_s. For the FEM the pressure scale
    does not enter; the ROM is stepped at every control step (1 kPa / scale, the nominal 1e5 Pa
    per value if it is to be calibrated), and so is the FEM of the pi_reference run (a row per
    step, no VTU)."""
    steps = rows = vtus = 0
    per_vtu = 0
    if config.write_vtu:
        if is_rom(plant):  # one arm's mesh times the arms: no full multi-arm System is built
            mesh, n = output_mesh(plant.arm_system), plant.n_arms
            per_vtu = vtu_bytes(n * plant.arm_system.n_nodes, n * len(mesh.tets), mesh.tets.shape[1], 2)
        else:
            mesh = ArmOutput(plant).output_mesh
            per_vtu = vtu_bytes(plant.system.n_nodes, len(mesh.tets), mesh.tets.shape[1], 2)
    if "periodic" in stages:
        dt = config.periodic_dt_s
        n = int(round(config.periodic_periods / config.periodic_frequency_hz / dt))
        steps, rows, vtus = (
            n,
            n // config.output_every + 1,
            n // max(1, int(round(config.vtu_every_s / dt))) + 1,
        )
    if "pi" in stages:
        h = config.pi_fem_dt_s
        if is_rom(plant):
            h = pi_params(config.pa_per_value or _NOMINAL_PA_PER_VALUE)[0].dt_s
        n_fem = int(np.ceil(config.pi_max_time_s / h))
        every = max(1, int(round(config.vtu_every_s * 10 / h)))
        q = len(config.quadrants)
        steps, rows, vtus = (
            steps + q * n_fem,
            rows + q * (n_fem // config.output_every + 1),
            vtus + q * (n_fem // every + 2),
        )
        if config.pi_reference is not None:  # the FEM at every control step, a row each, no VTU
            n_ref = int(
                np.ceil(
                    config.pi_max_time_s / pi_params(config.pa_per_value or _NOMINAL_PA_PER_VALUE)[0].dt_s
                )
            )
            steps, rows = steps + n_ref, rows + n_ref + 1
    if not config.write_vtu:
        vtus = 0
    return RunEstimate(steps, rows, rows * csv_row_bytes(16), vtus, vtus * per_vtu)


def reproduce(
    out: Path,
    config: ExperimentConfig | None = None,
    resume: bool = False,
    quiet: bool = False,
    stages: tuple[str, ...] = ("periodic", "pi"),
    force: bool = False,
) -> dict:
    """Run the stages into `out` (see the module docstring). A new run estimated beyond
    softquad.simulate.budget's limits (1e6 FEM steps, 20 GB) is refused with a SceneError
    before its folder is made, unless `force`."""
    out = Path(out)
    plant = None
    if not resume:
        refuse_non_empty(out)  # before the plant: building a default ROM takes minutes
        plant = build_arm_plant(config or ExperimentConfig.for_reproduce(), show_progress=not quiet)
        check_run_size(
            run_estimate(config or ExperimentConfig.for_reproduce(), plant, stages),
            force,
            "a larger --periodic-dt or --pi-fem-dt, fewer --periods or a shorter --pi-max-time",
        )
    config = prepare_run_dir(out, config or ExperimentConfig.for_reproduce(), resume)
    clean_temporaries(out)  # half-written files of a killed run (results are renamed into place)
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    _log(f"softquad reproduce -> {out}", quiet)
    plant = plant or build_arm_plant(config, show_progress=not quiet)
    counts = dict(plant.scene.meshes.counts)
    paper = " / ".join(str(PAPER_MESH_COUNTS[k]) for k in ("actuator_tets", "spine_tets", "cavity_triangles"))
    _log(
        f"arm mesh '{config.level}': actuator {counts['actuator_tets']} tets, spine "
        f"{counts['spine_tets']} tets, cavity walls {counts['cavity_triangles']} triangles "
        f"(paper: {paper}); {full_unknowns(plant)} unknowns",
        quiet,
    )
    _log(plant.scene.materials.describe(), quiet)
    plant_info = describe_plant(plant, config)
    _log(f"plant: {plant_info['summary']}", quiet)

    # 1. Gravity equilibrium (the unactuated arm).
    g_path = out / "gravity_state.npz"
    if g_path.exists():
        gstate = load_state(g_path)
    else:
        t = time.perf_counter()
        gstate = plant.equilibrium(load_steps=2)
        save_state(g_path, gstate)
        timings["gravity_s"] = time.perf_counter() - t
    sag = plant.tip_displacements(gstate)[0]
    _log(f"gravity: tip displacement {np.round(sag * 1e3, 3).tolist()} mm", quiet)

    # 2. Pressure scale.
    cal_path = out / "calibration.json"
    if config.pa_per_value is not None:
        pa_per_value = config.pa_per_value
        calibration = None
    elif cal_path.exists():
        calibration = json.loads(cal_path.read_text())
        pa_per_value = calibration["pa_per_value"]
    else:
        t = time.perf_counter()
        _log("calibrating the pressure scale to the paper's |dY| = 5 cm ...", quiet)
        cal: CalibrationResult = calibrate_pressure_scale(
            plant,  # type: ignore[arg-type]  # any arm plant: equilibrium, tiled, tip_displacements
            gstate,
            config.calibration_target_m,
            progress=None
            if quiet
            else (lambda p, dy: print(f"  {p / 1e3:6.1f} kPa -> |dY| = {dy * 100:.2f} cm", flush=True)),
        )
        calibration = asdict(cal)
        write_json(cal_path, calibration)
        pa_per_value = cal.pa_per_value
        timings["calibration_s"] = time.perf_counter() - t
    params, si = pi_params(pa_per_value)
    _log(
        f"pressure scale: 1 scene value = {pa_per_value / 1e3:.2f} kPa "
        f"(SOFA dt = {si.dt_scene * 1e3:.2f} ms in mm-kg-s); Pmax = {si.p_max_pa / 1e3:.1f} kPa",
        quiet,
    )

    results: dict = {
        "config": asdict(config),
        "counts": counts,
        "calibration": calibration,
        "pa_per_value": pa_per_value,
        "gravity_tip_displacement_m": sag.tolist(),
        "plant": plant_info,
        "n_unknowns": full_unknowns(plant),
    }
    # 2b. The ROM's error against the full FEM, measured in this run (static solves, cheap).
    if is_rom(plant) and config.rom_check:
        c_path = out / "rom_check.json"
        if c_path.exists():
            check = json.loads(c_path.read_text())
        else:
            t = time.perf_counter()
            _log("checking the reduced model against the full FEM (static solves) ...", quiet)
            check = rom_static_check(plant, gstate, rom_check_pressures(config, pa_per_value))
            write_json(c_path, check)
            timings["rom_check_s"] = time.perf_counter() - t
        plant_info["check"] = check
        _log(f"ROM check: {check['summary']}", quiet)
    # 3. Periodic experiment.
    if "periodic" in stages:
        pdir = out / "periodic"
        spath = pdir / "summary.json"
        if spath.exists():
            periodic = json.loads(spath.read_text())
        else:
            t = time.perf_counter()
            summary: PeriodicSummary = run_periodic(
                plant,
                config,
                config.periodic_amplitude * si.pa_per_value,
                config.periodic_offset * si.pa_per_value,
                config.periodic_frequency_hz,
                pdir,
                gstate,
                resume=resume,
                show_progress=not quiet,
            )
            periodic = summary.to_dict()
            write_json(spath, periodic)
            timings["periodic_s"] = time.perf_counter() - t
        results["periodic"] = periodic
        _log(
            f"periodic: max |dY| = {periodic['max_abs_dy_m'] * 100:.2f} cm, max |dX| = "
            f"{periodic['max_abs_dx_m'] * 100:.2f} cm (paper: 5 cm, 1.8 cm)",
            quiet,
        )
    # 4. PI experiment, one run per quadrant.
    if "pi" in stages:
        results["pi"] = {}
        for q in config.quadrants:
            qdir = out / "pi" / q
            spath = qdir / "summary.json"
            if spath.exists():
                summ = json.loads(spath.read_text())
            else:
                t = time.perf_counter()
                s: PISummary = run_pi_quadrant(
                    plant,
                    config,
                    params,
                    q,
                    QUADRANT_TARGETS_M[q],
                    qdir,
                    gstate,
                    resume=resume,
                    show_progress=not quiet,
                )
                summ = s.to_dict()
                write_json(spath, summ)
                timings[f"pi_{q}_s"] = time.perf_counter() - t
            results["pi"][q] = summ
            conv = (
                f"converged at t = {summ['time_to_converge_s']:.1f} s"
                if summ["converged"]
                else "NOT converged (unreachable: saturated at Pmax)"
                if summ["stopped_unreachable"]
                else "NOT converged"
            )
            _log(
                f"PI {q}: {conv}; final |p* - p| = {summ['final_position_error_m'] * 1e3:.3f} mm,"
                f" pressures {np.round(np.array(summ['final_pressures_pa']) / 1e3, 2).tolist()} kPa",
                quiet,
            )
        # 4b. The controller-rate reference of one quadrant and this run's error against it.
        if config.pi_reference is not None:
            results["pi_reference"] = pi_reference_stage(
                out, config, plant, params, gstate, results["pi"], resume, quiet, timings
            )
    # 5. The discretisation check (FEM runs): resumable case by case from convergence.json.
    # (the full FEM whatever the plant; a finer level too large to solve comes from the arm's
    # stored study when the run's own row agrees with it: experiments.convergence_stored)
    if config.convergence:
        _log("discretisation check (static solves: the other element order, the next finer level) ...", quiet)
        t = time.perf_counter()
        results["convergence"], results["convergence_note"] = run_cases_with_stored(
            config, out / "convergence.json", log=lambda s: _log(s, quiet)
        )
        if results["convergence_note"]:
            _log(f"  {results['convergence_note']}", quiet)
        timings["convergence_s"] = time.perf_counter() - t
    # 6. Figures and report.
    from softquad.experiments.report import write_report

    t = time.perf_counter()
    timings["total_s"] = time.perf_counter() - t0
    results["timings"] = timings
    results["machine"] = f"{platform.machine()} {platform.processor()} {platform.python_version()}"
    write_report(out, results, ArmOutput(plant), si)
    timings["report_s"] = time.perf_counter() - t
    write_json(out / "results.json", results)
    _log(f"report: {out / 'report.md'}", quiet)
    return results
