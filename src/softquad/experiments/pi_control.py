"""PI position control of the arm tip (paper sec. III-B, eq. 4-12, Figs. 6-7).

The controller (softquad.control.PIPressureController, eq. 4-12 exactly) runs every control step
dt_c (the paper's sampling interval). The arm is advanced with converged implicit Euler every
n = pi_fem_dt_s / dt_c control steps under the latest pressures. In between, the controller sees
the tip predicted to first order from the last FEM state,
    p(P) = p_FEM + J (P - P_FEM),   J = d tip / d P  (quasi-static sensitivity, solvers/sensitivity),
and every FEM step corrects it. This is valid because the controller's time scale (the paper's
gains ramp a cavity by ~0.1-1 kPa per second) is hundreds of times slower than the arm's, so the
arm is in equilibrium at every control step; without the prediction (pi_predictor = False) the
controller sees the tip of the last FEM step (zero-order hold), and its pressure increments over
one FEM step move the tip by more than the deadband, so it hunts around the target.
A run is converged when e_k = 0 (every cavity demand inside the deadband, eq. 6) has held for
pi_hold_s; the time to converge is when that hold began.
"""

from __future__ import annotations

import time as _time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from softquad.control.pi import PIParams, PIPressureController, PIState
from softquad.control.protocol import Observation
from softquad.experiments.arm_sim import ArmSimulation
from softquad.experiments.recorder import CsvRecorder, load_checkpoint, read_csv, save_checkpoint
from softquad.model.state import State
from softquad.viz.vtk_export import PvdWriter

COLUMNS = (
    ["time_s", "error_norm_m", "u_pa", "integral_m_s"]
    + [f"P{i}_pa" for i in range(1, 5)]
    + ["tip_dx_m", "tip_dy_m", "tip_dz_m", "ex_m", "ey_m", "ez_m", "newton_iterations"]
)


@dataclass(frozen=True)
class PISummary:
    label: str
    target_m: tuple[float, float, float]
    converged: bool
    time_to_converge_s: float | None
    stopped_unreachable: bool  # stopped early: saturated at Pmax with e_k no longer improving
    final_time_s: float
    final_error_norm_m: float  # e_k (eq. 7) at the end
    final_position_error_m: float  # |p* - p| at the end
    final_error_vector_m: tuple[float, float, float]  # p* - p (x, y, z) at the end
    final_tip_displacement_m: tuple[float, float, float]
    final_pressures_pa: tuple[float, float, float, float]
    max_pressures_pa: tuple[float, float, float, float]
    fem_dt_s: float
    control_dt_s: float
    fem_steps: int
    wall_s: float

    def to_dict(self) -> dict:
        return asdict(self)


def run_pi_quadrant(
    asim: ArmSimulation,
    params: PIParams,
    label: str,
    target_m,
    out_dir: Path,
    gravity_state: State,
    resume: bool = False,
    show_progress: bool = True,
) -> PISummary:
    cfg = asim.config
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = np.asarray(target_m, float)
    ctrl = PIPressureController(
        params.kp,
        params.ki,
        params.deadband_m,
        params.p_min_pa,
        params.p_max_pa,
        params.dt_s,
        target_offset_m=target,
    )
    n_sub = max(1, int(round(cfg.pi_fem_dt_s / params.dt_s)))
    h = n_sub * params.dt_s
    n_max = int(np.ceil(cfg.pi_max_time_s / h))
    ckpt_path = out_dir / "checkpoint.npz"
    ck = load_checkpoint(ckpt_path) if resume else None
    hold_start = None
    if ck is not None:
        state, extra = ck
        k0 = int(extra["step"])
        ctrl.set_state(PIState(extra["integral"], np.array(extra["pressures"]), extra["k"]))
        hold_start = extra["hold_start"]
    else:
        state = State(gravity_state.positions, np.zeros_like(gravity_state.velocities), 0.0)
        k0 = 0
    rec = CsvRecorder(out_dir / "pi.csv", COLUMNS, state.time if ck else None)
    pvd = PvdWriter(out_dir / "vtu", "pi", resume=ck is not None)
    if ck is not None:
        pvd.truncate_after(state.time)
    vtu_every = max(1, int(round(cfg.vtu_every_s * 10 / h)))  # PI runs are long: 10x sparser

    def record(state, info, iters):
        d = asim.tip_displacements(state)[0]
        row = {"time_s": state.time, "newton_iterations": iters}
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
        rec.write(row)

    t_start = _time.perf_counter()
    if k0 == 0:
        record(state, None, 0)
        asim.write_vtu(pvd, state, np.zeros(4))
    converged_at = None
    stalled = False
    best_e, best_t = np.inf, 0.0
    bar = tqdm(total=n_max, initial=k0, desc=f"PI {label}", unit="step", disable=not show_progress)
    k = k0
    p_fem = ctrl.pressures_pa
    for k in range(k0, n_max):
        tip_fem = asim.observation(state).tip_position_m
        J = asim.tip_pressure_sensitivity(state, p_fem) if cfg.pi_predictor else None
        for j in range(n_sub):
            tip = tip_fem if J is None else tip_fem + J @ (ctrl.pressures_pa - p_fem)
            obs = Observation(state.time + j * params.dt_s, tip, asim.tip_rest_arm_frame)
            pressures, info = ctrl.step(obs)
            t_ctrl = state.time + (j + 1) * params.dt_s
            if info.error_norm_m == 0.0:
                hold_start = t_ctrl if hold_start is None else hold_start
            else:
                hold_start = None
        t1 = (k + 1) * h
        state, st = asim.step(state, pressures, h)
        state = State(state.positions, state.velocities, t1)
        p_fem = pressures
        record(state, info, st.iterations)
        if (k + 1) % vtu_every == 0:
            asim.write_vtu(pvd, state, pressures)
        done = hold_start is not None and t1 - hold_start >= cfg.pi_hold_s
        if (k + 1) % cfg.checkpoint_every_steps == 0 or done or k + 1 == n_max:
            s = ctrl.state()
            save_checkpoint(
                ckpt_path,
                state,
                {
                    "step": k + 1,
                    "integral": s.integral,
                    "pressures": s.pressures_pa.tolist(),
                    "k": s.step,
                    "hold_start": hold_start,
                },
            )
        bar.update(1)
        bar.set_postfix(e_mm=f"{info.error_norm_m * 1e3:.3f}")
        if done:
            converged_at = hold_start
            break
        if info.error_norm_m < 0.99 * best_e:
            best_e, best_t = info.error_norm_m, t1
        if np.any(pressures >= params.p_max_pa) and t1 - best_t >= cfg.pi_stall_s:
            stalled = True
            break
    bar.close()
    rec.close()
    if converged_at is None and hold_start is not None and ck is not None:
        if state.time - hold_start >= cfg.pi_hold_s:  # resumed a finished run
            converged_at = hold_start
    if len(pvd.times) == 0 or state.time > pvd.times[-1]:
        asim.write_vtu(pvd, state, ctrl.pressures_pa)  # always keep the final state
    return summarize_pi(
        out_dir / "pi.csv",
        label,
        target,
        converged_at,
        h,
        params.dt_s,
        _time.perf_counter() - t_start,
        stalled,
    )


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
