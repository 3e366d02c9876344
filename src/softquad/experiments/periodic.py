"""Periodic pneumatic actuation (paper sec. III-A, eq. 2-3, Fig. 5).

P_left(t) = P0 + A sin(2 pi f t) in cavities 2 and 4, P_right(t) = P0 - A sin(2 pi f t) in 1 and
3. The arm starts in equilibrium under gravity with all cavities at P0 (where both signals start)
and is integrated with converged implicit Euler over `periodic_periods` periods. Displacements are
relative to the undeformed (gravity-free, unpressurised) tip, in the arm's frame. The plant is
the full FEM or the reduced model (RomArmPlant), which reconstructs the full mesh only for the
VTU steps.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from softquad.control.periodic import PeriodicController
from softquad.experiments.arm_plant import ArmOutput
from softquad.experiments.config import ExperimentConfig
from softquad.model.state import State
from softquad.plants.fem import FemArmPlant
from softquad.plants.rom import RomArmPlant
from softquad.progress import progress
from softquad.simulate import Checkpoint, CsvRecorder, LoopStatus, PvdRecorder, Schedule, simulate
from softquad.simulate.recorders import read_csv

COLUMNS = (
    ["time_s"]
    + [f"P{i}_pa" for i in range(1, 5)]
    + ["tip_dx_m", "tip_dy_m", "tip_dz_m"]
    + [f"V{i}_m3" for i in range(1, 5)]
    + ["newton_iterations", "arms_max_deviation_m", "factorizations"]
)


@dataclass(frozen=True)
class PeriodicSummary:
    amplitude_pa: float
    offset_pa: float
    frequency_hz: float
    dt_s: float
    duration_s: float
    steps: int
    max_abs_dy_m: float
    max_abs_dx_m: float
    max_abs_dz_m: float
    time_of_max_dy_s: float
    initial_tip_displacement_m: tuple[float, float, float]
    pressure_min_pa: float
    pressure_max_pa: float
    mean_newton_iterations: float
    wall_s: float

    def to_dict(self) -> dict:
        return asdict(self)


def run_periodic(
    plant: FemArmPlant | RomArmPlant,
    config: ExperimentConfig,
    amplitude_pa: float,
    offset_pa: float,
    frequency_hz: float,
    out_dir: Path,
    gravity_state: State,
    resume: bool = False,
    show_progress: bool = True,
) -> PeriodicSummary:
    """Eq. 2-3 on every arm of `plant`, from the equilibrium at P(0) under gravity, written to
    out_dir/periodic.csv (every step) and out_dir/vtu/periodic.pvd (every vtu_every_s)."""
    cfg = config
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ctrl = PeriodicController(amplitude_pa, offset_pa, frequency_hz, n_cavities=plant.n_inputs)
    dt = cfg.periodic_dt_s
    n_steps = int(round(cfg.periodic_periods / frequency_hz / dt))
    checkpoint = Checkpoint(out_dir / "checkpoint.npz", cfg.checkpoint_every_steps)
    resuming = resume and checkpoint.exists()
    if not resuming:
        p0 = ctrl(0.0)
        plant.reset(plant.equilibrium(p0, initial=gravity_state).at_time(0.0), pressures=p0)
    output = ArmOutput(plant)
    recorders: list = [CsvRecorder(out_dir / "periodic.csv", COLUMNS, _periodic_row, every=cfg.output_every)]
    if cfg.write_vtu:
        recorders.append(
            PvdRecorder(
                out_dir / "vtu",
                "periodic",
                lambda rec, w: output.write_vtu(w, plant.state, rec.observation.cavity_pressures_pa),
                every=max(1, int(round(cfg.vtu_every_s / dt))),
                record_final=False,
            )
        )
    t_start = time.perf_counter()
    bar = progress(n_steps, "periodic", disable=not show_progress)
    traj = simulate(
        plant,
        ctrl,
        Schedule(dt),
        n_steps * dt,
        recorders,
        checkpoint=checkpoint,
        resume=resume,
        progress=bar,
    )
    bar.close()
    if traj.status is LoopStatus.FAILED:
        from softquad.errors import ConvergenceError

        raise ConvergenceError(traj.message)
    return summarize_periodic(
        out_dir / "periodic.csv", amplitude_pa, offset_pa, frequency_hz, dt, time.perf_counter() - t_start
    )


def _periodic_row(rec) -> dict:
    o = rec.observation
    d = o.tip_displacements_m
    p = o.cavity_pressures_pa
    vols = o.cavity_volumes_m3
    row = {"time_s": rec.time_s, "newton_iterations": 0 if rec.report is None else rec.report.iterations}
    # Chord and PCG iterations reuse a factor: the factorisations are what a step costs.
    row["factorizations"] = getattr(rec.report, "factorizations", 0)
    row.update({f"P{i + 1}_pa": p[i] for i in range(4)})
    row.update({"tip_dx_m": d[0, 0], "tip_dy_m": d[0, 1], "tip_dz_m": d[0, 2]})
    row.update({f"V{i + 1}_m3": vols[i] for i in range(4)})
    row["arms_max_deviation_m"] = float(np.abs(d - d[0]).max())
    return row


def summarize_periodic(csv_path, amplitude_pa, offset_pa, frequency_hz, dt, wall_s):
    d = read_csv(csv_path)
    P = np.column_stack([d[f"P{i}_pa"] for i in range(1, 5)])
    i_max = int(np.argmax(np.abs(d["tip_dy_m"])))
    return PeriodicSummary(
        amplitude_pa=amplitude_pa,
        offset_pa=offset_pa,
        frequency_hz=frequency_hz,
        dt_s=dt,
        duration_s=float(d["time_s"][-1]),
        steps=len(d["time_s"]) - 1,
        max_abs_dy_m=float(np.abs(d["tip_dy_m"]).max()),
        max_abs_dx_m=float(np.abs(d["tip_dx_m"]).max()),
        max_abs_dz_m=float(np.abs(d["tip_dz_m"]).max()),
        time_of_max_dy_s=float(d["time_s"][i_max]),
        initial_tip_displacement_m=(
            float(d["tip_dx_m"][0]),
            float(d["tip_dy_m"][0]),
            float(d["tip_dz_m"][0]),
        ),
        pressure_min_pa=float(P.min()),
        pressure_max_pa=float(P.max()),
        mean_newton_iterations=float(np.mean(d["newton_iterations"][1:])),
        wall_s=wall_s,
    )
