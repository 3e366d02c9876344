"""PI position control of the arm tip (paper sec. III-B, eq. 4-12, Figs. 6-7).

The controller (softquad.control.PIPressureController, eq. 4-12 exactly, one per arm) runs every
control step dt_c (the paper's sampling interval) in the one simulation loop. The plant is the
quasi-static arm (softquad.plants.QuasiStaticArmPlant): the FEM is advanced with converged
implicit Euler every n = pi_fem_dt_s / dt_c control steps under the latest pressures, and in
between the controller sees the tip predicted to first order from the last FEM state,
    p(P) = p_FEM + J (P - P_FEM),   J = d tip / d P  (quasi-static sensitivity),
which every FEM step corrects. This is valid because the controller's time scale (the paper's
gains ramp a cavity by ~0.1-1 kPa per second) is hundreds of times slower than the arm's, so the
arm is in equilibrium at every control step; without the prediction (pi_predictor = False) the
controller sees the tip of the last FEM step (zero-order hold), and its pressure increments over
one FEM step move the tip by more than the deadband, so it hunts around the target.
With the reduced-order plant (softquad.plants.rom.RomArmPlant, `--plant rom`) there is no
prediction: the ROM is stepped by implicit Euler at every control step dt_c (pi_fem_dt_s and
pi_predictor do not apply), and the convergence and stall tests run at every step.
A run is converged when e_k = 0 (every cavity demand inside the deadband, eq. 6) has held for
pi_hold_s (checked at FEM steps); the time to converge is when that hold began. It stops early
as unreachable when a cavity sits at Pmax and e_k has not improved by 1 % for pi_stall_s.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from softquad.control.arms import PerArmPI
from softquad.control.pi import PIParams
from softquad.experiments.arm_plant import ArmOutput, is_rom
from softquad.experiments.config import ExperimentConfig
from softquad.model.state import State
from softquad.plants.fem import FemArmPlant
from softquad.plants.quasi_static import QuasiStaticArmPlant
from softquad.plants.rom import RomArmPlant
from softquad.progress import progress
from softquad.simulate import Checkpoint, CsvRecorder, LoopStatus, PvdRecorder, Schedule, simulate
from softquad.simulate.recorders import read_csv

COLUMNS = (
    ["time_s", "error_norm_m", "u_pa", "integral_m_s"]
    + [f"P{i}_pa" for i in range(1, 5)]
    + ["tip_dx_m", "tip_dy_m", "tip_dz_m", "ex_m", "ey_m", "ez_m", "newton_iterations", "factorizations"]
)


@dataclass(frozen=True)
class PISummary:
    label: str
    target_m: tuple[float, ...]
    converged: bool
    time_to_converge_s: float | None
    stopped_unreachable: bool  # stopped early: saturated at Pmax with e_k no longer improving
    final_time_s: float
    final_error_norm_m: float  # e_k (eq. 7) at the end
    final_position_error_m: float  # |p* - p| at the end
    final_error_vector_m: tuple[float, ...]  # p* - p (x, y, z) at the end
    final_tip_displacement_m: tuple[float, ...]
    final_pressures_pa: tuple[float, ...]
    max_pressures_pa: tuple[float, ...]
    fem_dt_s: float  # plant step (FEM step, or the control step for the ROM)
    control_dt_s: float
    fem_steps: int  # CSV rows after the first (the plant steps when output_every = 1)
    wall_s: float

    def to_dict(self) -> dict:
        return asdict(self)


class PIStop:
    """When a PI quadrant run ends: converged (e_k = 0 held for hold_s) or unreachable
    (a cavity at Pmax and e_k not improved by 1 % for stall_s). Checked at FEM steps; its
    state is part of the checkpoint, so a resumed run stops exactly where the uninterrupted
    one does."""

    def __init__(self, p_max_pa: float, hold_s: float, stall_s: float, every: int):
        self.p_max_pa, self.hold_s, self.stall_s, self.every = p_max_pa, hold_s, stall_s, every
        self.hold_start: float | None = None
        self.best_e, self.best_t = np.inf, 0.0
        self.converged_at: float | None = None
        self.stalled = False

    @property
    def stopped(self) -> bool:
        return self.converged_at is not None or self.stalled

    def __call__(self, rec) -> bool:
        info = rec.controller.last_info
        if info.error_norm_m == 0.0:
            self.hold_start = rec.time_s if self.hold_start is None else self.hold_start
        else:
            self.hold_start = None
        if rec.k % self.every:
            return False
        t1 = rec.time_s
        if self.hold_start is not None and t1 - self.hold_start >= self.hold_s:
            self.converged_at = self.hold_start
            return True
        if info.error_norm_m < 0.99 * self.best_e:
            self.best_e, self.best_t = info.error_norm_m, t1
        if np.any(info.pressures_pa >= self.p_max_pa) and t1 - self.best_t >= self.stall_s:
            self.stalled = True
        return self.stalled

    def save_state(self) -> dict:
        return {
            "hold_start": self.hold_start,
            "best_e": None if not np.isfinite(self.best_e) else float(self.best_e),
            "best_t": float(self.best_t),
            "converged_at": self.converged_at,
            "stalled": bool(self.stalled),
        }

    def restore_state(self, saved: dict) -> None:
        self.hold_start = saved["hold_start"]
        self.best_e = np.inf if saved["best_e"] is None else float(saved["best_e"])
        self.best_t = float(saved["best_t"])
        self.converged_at = saved["converged_at"]
        self.stalled = bool(saved["stalled"])


def fem_substeps(pi_fem_dt_s: float, control_dt_s: float) -> int:
    """Control steps per FEM step, round(pi_fem_dt_s / dt_c) and at least 1: with 1 the FEM is
    advanced at every control step (the controller-rate reference, nothing predicted)."""
    return max(1, int(round(pi_fem_dt_s / control_dt_s)))


def run_pi_quadrant(
    plant: FemArmPlant | RomArmPlant,
    config: ExperimentConfig,
    params: PIParams,
    label: str,
    target_m,
    out_dir: Path,
    gravity_state: State,
    resume: bool = False,
    show_progress: bool = True,
) -> PISummary:
    cfg = config
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = np.asarray(target_m, float)
    ctrl = PerArmPI(params, target, n_cavities=plant.n_inputs)
    # Control steps per FEM step: every n_sub-th control step advances the plant (FEM); the
    # ROM is cheap enough to be stepped at every control step, with no predictor in between.
    per_fem = fem_substeps(cfg.pi_fem_dt_s, params.dt_s)
    n_sub = 1 if is_rom(plant) else per_fem
    h = n_sub * params.dt_s
    n_fem = int(np.ceil(cfg.pi_max_time_s / h))
    plant.reset(State(gravity_state.positions, np.zeros_like(gravity_state.velocities), 0.0))
    stepped: RomArmPlant | QuasiStaticArmPlant = (
        plant
        if isinstance(plant, RomArmPlant)
        else QuasiStaticArmPlant(plant, n_sub, predictor=cfg.pi_predictor)
    )
    stop = PIStop(params.p_max_pa, cfg.pi_hold_s, cfg.pi_stall_s, n_sub)
    # Checkpoints every checkpoint_every_steps FEM steps' worth of simulated time on either plant.
    checkpoint = Checkpoint(out_dir / "checkpoint.npz", cfg.checkpoint_every_steps * per_fem)
    output = ArmOutput(plant)
    vtu_every = max(1, int(round(cfg.vtu_every_s * 10 / h)))  # PI runs are long: 10x sparser
    recorders: list = [
        CsvRecorder(
            out_dir / "pi.csv",
            COLUMNS,
            lambda rec: _pi_row(rec, target),
            every=n_sub * cfg.output_every,
            record_final=True,
        )
    ]
    if cfg.write_vtu:
        recorders.append(
            PvdRecorder(
                out_dir / "vtu",
                "pi",
                lambda rec, w: output.write_vtu(w, plant.state, rec.observation.cavity_pressures_pa),
                every=vtu_every * n_sub,
            )
        )
    t_start = time.perf_counter()
    bar = progress(n_fem * n_sub, f"PI {label}", disable=not show_progress)
    traj = simulate(
        stepped,
        ctrl,
        Schedule(params.dt_s),
        n_fem * n_sub * params.dt_s,
        recorders,
        stop=stop,
        checkpoint=checkpoint,
        resume=resume,
        progress=bar,
    )
    bar.close()
    if traj.status is LoopStatus.FAILED:
        from softquad.errors import ConvergenceError

        raise ConvergenceError(traj.message)
    return summarize_pi(
        out_dir / "pi.csv",
        label,
        target,
        stop.converged_at,
        h,
        params.dt_s,
        time.perf_counter() - t_start,
        stop.stalled,
    )


def _pi_row(rec, target: np.ndarray) -> dict:
    d = rec.observation.tip_displacements_m[0]
    info = rec.controller.last_info if rec.k > 0 else None
    row = {"time_s": rec.time_s, "newton_iterations": 0 if rec.report is None else rec.report.iterations}
    # Chord and PCG iterations reuse a factor: the factorisations are what a step costs.
    row["factorizations"] = getattr(rec.report, "factorizations", 0)
    if info is None:
        e = target - d
        row.update(error_norm_m=np.nan, u_pa=0.0, integral_m_s=0.0)
        P = np.zeros(4)
    else:
        e = info.error_m
        row.update(error_norm_m=info.error_norm_m, u_pa=info.u_pa, integral_m_s=info.integral_m_s)
        P = info.pressures_pa
    row.update({f"P{i + 1}_pa": P[i] for i in range(4)})
    row.update(tip_dx_m=d[0], tip_dy_m=d[1], tip_dz_m=d[2], ex_m=e[0], ey_m=e[1], ez_m=e[2])
    return row


def summarize_pi(
    csv_path, label, target, converged_at, fem_dt, control_dt, wall_s, stalled=False
) -> PISummary:
    d = read_csv(csv_path)
    P = np.column_stack([d[f"P{i}_pa"] for i in range(1, 5)])
    tip = np.array([d["tip_dx_m"][-1], d["tip_dy_m"][-1], d["tip_dz_m"][-1]])
    return PISummary(
        label=label,
        target_m=tuple(float(v) for v in target),
        converged=converged_at is not None,
        time_to_converge_s=None if converged_at is None else float(converged_at),
        stopped_unreachable=bool(stalled),
        final_time_s=float(d["time_s"][-1]),
        final_error_norm_m=float(d["error_norm_m"][-1]),
        final_position_error_m=float(np.linalg.norm(np.asarray(target) - tip)),
        final_error_vector_m=tuple(float(v) for v in np.asarray(target) - tip),
        final_tip_displacement_m=tuple(float(v) for v in tip),
        final_pressures_pa=tuple(float(v) for v in P[-1]),
        max_pressures_pa=tuple(float(v) for v in P.max(axis=0)),
        fem_dt_s=fem_dt,
        control_dt_s=control_dt,
        fem_steps=len(d["time_s"]) - 1,
        wall_s=wall_s,
    )
