"""Periodic pneumatic actuation (paper sec. III-A, eq. 2-3, Fig. 5).

P_left(t) = P0 + A sin(2 pi f t) in cavities 2 and 4, P_right(t) = P0 - A sin(2 pi f t) in 1 and
3. The arm starts in equilibrium under gravity with all cavities at P0 (where both signals start)
and is integrated with converged implicit Euler over `periodic_periods` periods. Displacements are
relative to the undeformed (gravity-free, unpressurised) tip, in the arm's frame.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from softquad.control.periodic import PeriodicController
from softquad.experiments.arm_sim import ArmSimulation
from softquad.experiments.recorder import CsvRecorder, load_checkpoint, save_checkpoint
from softquad.model.state import State
from softquad.viz.vtk_export import PvdWriter

COLUMNS = (
    ["time_s"]
    + [f"P{i}_pa" for i in range(1, 5)]
    + ["tip_dx_m", "tip_dy_m", "tip_dz_m"]
    + [f"V{i}_m3" for i in range(1, 5)]
    + ["newton_iterations", "arms_max_deviation_m"]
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
    asim: ArmSimulation,
    amplitude_pa: float,
    offset_pa: float,
    frequency_hz: float,
    out_dir: Path,
    gravity_state: State,
    resume: bool = False,
    show_progress: bool = True,
) -> PeriodicSummary:
    import time as _time

    cfg = asim.config
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ctrl = PeriodicController(amplitude_pa, offset_pa, frequency_hz)
    dt = cfg.periodic_dt_s
    n_steps = int(round(cfg.periodic_periods / frequency_hz / dt))
    ckpt_path = out_dir / "checkpoint.npz"
    ck = load_checkpoint(ckpt_path) if resume else None
    if ck is not None:
        state, extra = ck
        k0 = int(extra["step"])
    else:
        state = asim.equilibrium(ctrl.pressures(0.0), initial=gravity_state)
        state = State(state.positions, state.velocities, 0.0)
        k0 = 0
    rec = CsvRecorder(out_dir / "periodic.csv", COLUMNS, state.time if ck else None)
    pvd = PvdWriter(out_dir / "vtu", "periodic", resume=ck is not None)
    if ck is not None:
        pvd.truncate_after(state.time)
    vtu_every = max(1, int(round(cfg.vtu_every_s / dt)))

    def record(state, p, iters):
        d = asim.tip_displacements(state)
        vols = asim.cavity_volumes(state)[0]
        row = {"time_s": state.time, "newton_iterations": iters}
        row.update({f"P{i + 1}_pa": p[i] for i in range(4)})
        row.update({"tip_dx_m": d[0, 0], "tip_dy_m": d[0, 1], "tip_dz_m": d[0, 2]})
        row.update({f"V{i + 1}_m3": vols[i] for i in range(4)})
        row["arms_max_deviation_m"] = float(np.abs(d - d[0]).max())
        rec.write(row)

    t_start = _time.perf_counter()
    if k0 == 0:
        p0 = ctrl.pressures(0.0)
        record(state, p0, 0)
        asim.write_vtu(pvd, state, p0)
    bar = tqdm(total=n_steps, initial=k0, desc="periodic", unit="step", disable=not show_progress)
    for k in range(k0, n_steps):
        t1 = (k + 1) * dt
        p = ctrl.pressures(t1)  # backward Euler: loads at the end of the step
        state, st = asim.step(state, p, dt)
        state = State(state.positions, state.velocities, t1)  # no drift in t
        record(state, p, st.iterations)
        if (k + 1) % vtu_every == 0:
            asim.write_vtu(pvd, state, p)
        if (k + 1) % cfg.checkpoint_every_steps == 0 or k + 1 == n_steps:
            save_checkpoint(ckpt_path, state, {"step": k + 1})
        bar.update(1)
        bar.set_postfix(dy_cm=f"{asim.tip_displacements(state)[0, 1] * 100:+.2f}")
    bar.close()
    rec.close()
    return summarize_periodic(
        out_dir / "periodic.csv",
        amplitude_pa,
        offset_pa,
        frequency_hz,
        dt,
        _time.perf_counter() - t_start,
    )


def summarize_periodic(csv_path, amplitude_pa, offset_pa, frequency_hz, dt, wall_s):
    from softquad.experiments.recorder import read_csv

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
