"""Run a flight scenario and write its folder: trajectory.csv, summary.json, plots.

``run_scenario(name_or_toml, out_dir, mixer="morphing", arms=None, duration=None)`` is what
``softquad fly`` calls; it knows nothing about the command line.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from softquad.errors import SceneError
from softquad.quad.arms import ArmSet, RigidArms
from softquad.quad.flight import FlightLog, fly
from softquad.quad.params import VehicleParams, load_vehicle
from softquad.quad.scenario import Scenario, load_scenario
from softquad.quad.vehicle import Quadrotor

__all__ = ["run_scenario", "trajectory_columns", "summarize", "write_trajectory_csv", "make_arms"]

ARM_KINDS = ("rigid", "fem", "quasi-static", "rom")


def make_arms(
    arms: str | ArmSet | None,
    params: VehicleParams,
    level: str = "tiny",
    update_every: int = 10,
    arm_every: int = 1,
    rom: str | Path | None = None,
) -> ArmSet:
    """An ArmSet from a name or an instance (the one place a string picks the arms):
    'rigid' (default), 'fem' (FemArms at mesh `level`), 'quasi-static' (QuasiStaticArms,
    re-solved every `update_every` control steps), 'rom' (RomArms: the reduced arm at mesh
    `level`, stepped every `arm_every` control steps, on the ROM folder `rom`, default the
    flight ROM of softquad.reduced.arm_rom.flight_rom, built on first use)."""
    if arms is None or arms == "rigid":
        return RigidArms.from_params(params)
    if isinstance(arms, str):
        if arms == "fem":
            from softquad.quad.fem_arms import FemArms

            return FemArms(params, level=level)
        if arms == "quasi-static":
            from softquad.quad.fem_arms import QuasiStaticArms

            return QuasiStaticArms(params, update_every, level=level)
        if arms == "rom":
            from softquad.quad.rom_arms import RomArms

            if rom is None:
                from softquad.reduced.arm_rom import flight_rom

                rom = flight_rom(level)
            return RomArms(params, level=level, rom=rom, arm_every=arm_every)
        raise SceneError(f"unknown arms {arms!r}; use one of {ARM_KINDS}")
    if not isinstance(arms, ArmSet):
        raise SceneError(f"arms must be one of {ARM_KINDS} or an ArmSet, got {type(arms).__name__}")
    return arms


def trajectory_columns(n_rotors: int = 4, n_arms: int = 4) -> list[str]:
    cols = ["time_s", "x_m", "y_m", "z_m", "qw", "qx", "qy", "qz", "p_rad_s", "q_rad_s", "r_rad_s"]
    cols += [f"thrust{i + 1}_n" for i in range(n_rotors)]
    cols += [f"omega{i + 1}_rad_s" for i in range(n_rotors)]
    cols += [
        "x_ref_m",
        "y_ref_m",
        "z_ref_m",
        "yaw_ref_deg",
        "position_error_m",
        "attitude_error_deg",
        "saturated",
    ]
    cols += [f"tip{k + 1}_d{c}_m" for k in range(n_arms) for c in "xyz"]
    cols += [f"arm{k + 1}_p{i + 1}_pa" for k in range(n_arms) for i in range(4)]
    cols += [f"rotor{i + 1}_tilt_deg" for i in range(n_rotors)]
    cols += [f"rotor{i + 1}_d{c}_m" for i in range(n_rotors) for c in "xyz"]
    return cols


def rotor_tilts_deg(log: FlightLog) -> np.ndarray:
    """(N, n): angle of each rotor axis from the body z axis, deg."""
    return np.degrees(np.arccos(np.clip(log.rotor_axes[..., 2], -1.0, 1.0)))


def rotor_offsets_m(log: FlightLog, nominal_positions: np.ndarray) -> np.ndarray:
    """(N, n, 3): each rotor point minus its nominal one, both from their own com, m."""
    return log.rotor_positions_m - nominal_positions[None]


def write_trajectory_csv(log: FlightLog, path: Path, nominal_positions: np.ndarray) -> None:
    n = len(log.time_s)
    table = np.column_stack(
        [
            log.time_s,
            log.position_m,
            log.quaternion,
            log.angular_velocity_rad_s,
            log.rotor_thrusts_n,
            log.rotor_speeds_rad_s,
            log.reference_position_m,
            np.degrees(log.reference_yaw_rad),
            log.position_error_m,
            log.attitude_error_deg,
            log.saturated.astype(float),
            log.tip_displacements_m.reshape(n, -1),
            log.cavity_pressures_pa.reshape(n, -1),
            rotor_tilts_deg(log),
            rotor_offsets_m(log, nominal_positions).reshape(n, -1),
        ]
    )
    cols = trajectory_columns(log.rotor_thrusts_n.shape[1], log.tip_displacements_m.shape[1])
    from softquad.atomic import atomic_path

    with atomic_path(path) as tmp, tmp.open("w") as fh:
        np.savetxt(fh, table, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")


def summarize(log: FlightLog, nominal_positions: np.ndarray | None = None) -> dict:
    """The scenario's figures of merit (SI units in the key names)."""
    e, a = log.position_error_m, log.attitude_error_deg
    extra = {}
    if nominal_positions is not None:
        extra = {
            "max_rotor_tilt_deg": float(rotor_tilts_deg(log).max()),
            "max_rotor_offset_m": float(
                np.linalg.norm(rotor_offsets_m(log, nominal_positions), axis=2).max()
            ),
        }
    return {
        "rms_position_error_m": float(np.sqrt(np.mean(e**2))),
        "max_position_error_m": float(e.max()),
        "final_position_error_m": float(e[-1]),
        "rms_attitude_error_deg": float(np.sqrt(np.mean(a**2))),
        "max_attitude_error_deg": float(a.max()),
        "peak_thrust_n": float(log.rotor_thrusts_n.max()),
        "motor_saturated": bool(log.saturated.any()),
        "saturated_fraction": float(log.saturated.mean()),
        "max_lateral_force_n": float(log.lateral_force_n.max()),
        "rms_moment_error_nm": float(np.sqrt(np.mean(log.moment_error_nm**2))),
        "max_moment_error_nm": float(log.moment_error_nm.max()),
        "max_allocation_residual": float(log.allocation_residual.max()),
        "max_tip_deflection_m": float(np.linalg.norm(log.tip_displacements_m, axis=2).max()),
        **extra,
    }


def run_scenario(
    name_or_toml: str | Path,
    out_dir: str | Path,
    mixer: str = "morphing",
    arms: str | ArmSet | None = None,
    duration: float | None = None,
    plots: bool = True,
    level: str = "tiny",
    update_every: int = 10,
    coupling: str = "momentum",
    pvd_rate_hz: float = 0.0,
    progress: bool = False,
    arm_rate_hz: float | None = None,
    rom: str | Path | None = None,
) -> dict:
    """Fly a scenario (name or TOML path), write trajectory.csv, summary.json and plots to out_dir.

    mixer: 'morphing' (default), 'fixed' or 'compliant'; arms: 'rigid' (default), 'fem', 'quasi-static',
    'rom' or an ArmSet; level: arm mesh level for the FEM arms; update_every: control steps
    per quasi-static solve; coupling: 'momentum' (default) or 'staggered' (soft arms);
    duration (s) overrides the scenario's; pvd_rate_hz > 0 also writes vehicle.pvd (hub boxes
    and arm meshes in the world frame) at that rate; arm_rate_hz (ROM arms): how often the
    arms are stepped (default: every control step; it must divide the control rate); rom: the
    ROM folder of the ROM arms (default: the flight ROM of the level). Returns the summary dict
    (also written as summary.json).
    """
    scenario: Scenario = load_scenario(name_or_toml)
    if duration is not None and not (np.isfinite(duration) and duration > 0):
        raise SceneError(f"duration must be a positive time in s, got {duration}")
    if not (np.isfinite(pvd_rate_hz) and pvd_rate_hz >= 0):
        raise SceneError(f"pvd_rate_hz must be >= 0 Hz (0: no PVD), got {pvd_rate_hz}")
    params = load_vehicle(scenario.vehicle)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    wall = time.perf_counter()
    arm_every = _arm_every(params.control.rate_hz, arm_rate_hz)
    arm_set = make_arms(arms, params, level, update_every, arm_every, rom)
    p0 = scenario.pressure(0.0)
    vehicle = Quadrotor(params, arm_set, coupling, p0)
    vehicle.reset(vehicle.hover_state(scenario.initial_position_m, scenario.initial_yaw_rad, p0), p0)
    setup = time.perf_counter() - wall
    t_end = scenario.duration_s if duration is None else float(duration)
    callback = _callbacks(vehicle, out, params.control.dt, t_end, pvd_rate_hz, progress)
    wall, cpu = time.perf_counter(), time.process_time()
    log = fly(vehicle, scenario.trajectory, t_end, mixer, scenario.pressure, callback)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    nominal = vehicle.nominal_rotor_positions()
    summary = {
        "scenario": scenario.name,
        "mixer": log.mixer,
        "arms": type(arm_set).__name__,
        "arms_level": getattr(arm_set, "level", None),
        "coupling": coupling if vehicle.soft else None,
        "vehicle": params.name,
        "duration_s": t_end,
        "control_rate_hz": params.control.rate_hz,
        "n_steps": len(log.time_s) - 1,
        "vehicle_mass_kg": vehicle.total_mass,
        **summarize(log, nominal),
        "setup_time_s": setup,
        "wall_time_s": wall,
        "wall_s_per_simulated_s": wall / t_end,
        "cpu_s_per_simulated_s": cpu / t_end,  # this process, all its threads, the flight loop
    }
    if hasattr(arm_set, "update_every"):
        summary["update_every"] = arm_set.update_every
    if hasattr(arm_set, "arm_every"):
        summary["arm_every"] = arm_set.arm_every
        summary["arm_rate_hz"] = params.control.rate_hz / arm_set.arm_every
    write_trajectory_csv(log, out / "trajectory.csv", nominal)
    write_json(out / "summary.json", summary)
    if plots:
        title = f"{scenario.name} ({log.mixer} mixer, {type(arm_set).__name__})"
        plot_flight_files = _plot(log, out, title, params.rotor.thrust_max_n)
        summary["plots"] = [p.name for p in plot_flight_files]
        write_json(out / "summary.json", summary)
    return summary


def _arm_every(control_rate_hz: float, arm_rate_hz: float | None) -> int:
    """Control steps per arm step for an arm rate (Hz); it must divide the control rate."""
    if arm_rate_hz is None:
        return 1
    if not (np.isfinite(arm_rate_hz) and 0 < arm_rate_hz <= control_rate_hz):
        raise SceneError(
            f"arm rate must be in (0, {control_rate_hz:g}] Hz (the control rate), got {arm_rate_hz}"
        )
    n = int(round(control_rate_hz / arm_rate_hz))
    if abs(n * arm_rate_hz - control_rate_hz) > 1e-9 * control_rate_hz:
        raise SceneError(
            f"arm rate {arm_rate_hz:g} Hz must divide the control rate {control_rate_hz:g} Hz "
            f"(e.g. {control_rate_hz / max(n, 1):g} Hz)"
        )
    return n


def write_json(path: Path, data: dict) -> None:
    from softquad.atomic import atomic_path

    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2) + "\n")


def _callbacks(vehicle: Quadrotor, out: Path, dt: float, t_end: float, pvd_rate_hz: float, progress: bool):
    """One callback for fly(): the PVD at pvd_rate_hz and a progress line every ~1 % of the run."""
    every = max(1, int(round(1.0 / (pvd_rate_hz * dt)))) if pvd_rate_hz > 0 else 0
    pvd = None
    if every:
        from softquad.quad.vehicle_vtk import VehiclePvd

        pvd = VehiclePvd(out, vehicle)
    n_steps = max(1, int(round(t_end / dt)))
    report = max(1, n_steps // 100)
    start = time.perf_counter()

    def callback(k: int, t: float, pressures: np.ndarray) -> None:
        if pvd is not None and k % every == 0:
            pvd.write(t, pressures)
        if progress and (k % report == 0 or k == n_steps):
            spent = time.perf_counter() - start
            print(
                f"  t = {t:.3f} s of {t_end:g} s ({100 * k / n_steps:.0f} %), wall {spent:.0f} s", flush=True
            )

    return callback


def _plot(log: FlightLog, out: Path, title: str, thrust_max_n: float) -> list[Path]:
    from softquad.quad.plots import plot_flight  # matplotlib only when plots are asked for

    return plot_flight(log, out, title, thrust_max_n)
