"""One simulation loop for every run: scenes, the paper's experiments, flight.

    obs_0 = plant.observation
    for k = 0, 1, ...:   t_{k+1} = min(t_0 + (k+1) dt, t_end)
        u_k     = controller(t_{k+1}, obs_k)      # inputs over the step that ends at t_{k+1}
        obs_k+1 = plant.step(u_k, t_{k+1} - t_k)
        recorders see (k+1, t_{k+1}, obs, control, report); stop(record) may end the run;
        a checkpoint (plant, controller and stop states) is written every few steps.

Implicit integrators take their loads at the end of a step, so an open-loop schedule is
sampled at t_{k+1} and a feedback controller acts on the observation at t_k. Times are computed
as t_0 + k dt (no accumulated drift). The loop never loses results: recorders flush as they go;
a failed step ends the run with status "failed" and its message, Ctrl-C with "interrupted"
(re-raised after the recorders are closed).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Protocol

import numpy as np

from softquad.errors import ConvergenceError, SceneError
from softquad.model.observation import Observation
from softquad.model.state import Control
from softquad.plants.base import Plant, as_control

__all__ = ["LoopStatus", "Recorder", "Schedule", "StepRecord", "StopCondition", "Trajectory", "simulate"]


class LoopStatus(StrEnum):
    COMPLETED = "completed"  # reached t_end
    STOPPED = "stopped"  # a stop condition ended the run (e.g. the PI converged)
    FAILED = "failed"  # a step failed (see message)
    INTERRUPTED = "interrupted"  # Ctrl-C / SIGTERM


@dataclass(frozen=True)
class Schedule:
    """Step times t_k = t_start + k dt; the last step is shortened to end at t_end."""

    dt: float
    t_start: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise SceneError(f"schedule: dt must be a positive number of seconds, got {self.dt!r}")

    def n_steps(self, t_end: float) -> int:
        return max(0, math.ceil((t_end - self.t_start) / self.dt - 1e-9))

    def time(self, k: int, t_end: float) -> float:
        return min(self.t_start + k * self.dt, t_end)


@dataclass(frozen=True)
class StepRecord:
    """What recorders and stop conditions see after step k (k = 0: the initial state)."""

    k: int
    time_s: float
    observation: Observation
    control: Control | None
    report: object | None  # the plant's StepReport (None for k = 0)
    controller: object
    plant: Plant
    last: bool = False  # the final step of the schedule


class Recorder(Protocol):
    def start(self, record: StepRecord, resumed: bool) -> None: ...

    def record(self, record: StepRecord) -> None: ...

    def finish(self, record: StepRecord, status: LoopStatus) -> None: ...


class StopCondition(Protocol):
    def __call__(self, record: StepRecord, /) -> bool: ...

    def save_state(self) -> dict: ...

    def restore_state(self, saved: dict) -> None: ...


@dataclass
class Trajectory:
    """The run as arrays (every `keep_every`-th step and the last): times (T,) s, tip positions
    (T, k, 3) m, cavity pressures (T, c) Pa, volumes (T, c) m^3, Newton iterations (T,)."""

    status: LoopStatus = LoopStatus.COMPLETED
    message: str = ""
    steps: int = 0
    times: list = field(default_factory=list)
    tip_positions_m: list = field(default_factory=list)
    cavity_pressures_pa: list = field(default_factory=list)
    cavity_volumes_m3: list = field(default_factory=list)
    iterations: list = field(default_factory=list)
    final_observation: Observation | None = None

    def _keep(self, rec: StepRecord) -> None:
        o = rec.observation
        self.times.append(rec.time_s)
        self.tip_positions_m.append(o.tip_positions_m)
        self.cavity_pressures_pa.append(o.cavity_pressures_pa)
        self.cavity_volumes_m3.append(o.cavity_volumes_m3)
        self.iterations.append(0 if rec.report is None else getattr(rec.report, "iterations", 0))

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "time_s": np.array(self.times),
            "tip_positions_m": np.array(self.tip_positions_m),
            "cavity_pressures_pa": np.array(self.cavity_pressures_pa),
            "cavity_volumes_m3": np.array(self.cavity_volumes_m3),
            "newton_iterations": np.array(self.iterations),
        }


def _sync(recorders) -> None:
    """Wait for the files that recorders write in the background (PvdRecorder(background=True))."""
    for r in recorders:
        sync = getattr(r, "sync", None)
        if sync is not None:
            sync()


def simulate(
    plant: Plant,
    controller,
    schedule: Schedule,
    t_end: float,
    recorders=(),
    stop: StopCondition | None = None,
    checkpoint=None,
    resume: bool = False,
    progress=None,
    keep_every: int = 1,
) -> Trajectory:
    """Run `controller` on `plant` from the plant's current state up to t_end.

    checkpoint: a softquad.simulate.Checkpoint; with resume=True and a checkpoint on disk the
    run continues from it exactly (plant, controller and stop states restored).
    progress: an object with update(n) / set_postfix(**kw) (softquad.progress) or None.
    """
    n = schedule.n_steps(t_end)
    k0 = 0
    if resume and checkpoint is not None and checkpoint.exists():
        k0 = checkpoint.restore(plant, controller, stop)
    traj = Trajectory()
    obs = plant.observation
    first = StepRecord(k0, schedule.time(k0, t_end), obs, None, None, controller, plant, k0 >= n)
    for r in recorders:
        r.start(first, resumed=k0 > 0)
    traj._keep(first)
    if progress is not None and k0:
        progress.update(k0)
    rec = first
    status = LoopStatus.COMPLETED
    if stop is not None and getattr(stop, "stopped", False):
        n = k0  # resumed a run that had already stopped: nothing left to do
        status = LoopStatus.STOPPED
    try:
        for k in range(k0, n):
            t0, t1 = schedule.time(k, t_end), schedule.time(k + 1, t_end)
            control = as_control(controller(t1, obs), plant.n_inputs)
            obs = plant.step(control, t1 - t0)
            rec = StepRecord(
                k + 1, t1, obs, control, getattr(plant, "last_report", None), controller, plant, k + 1 == n
            )
            for r in recorders:
                r.record(rec)
            if (k + 1) % keep_every == 0 or rec.last:
                traj._keep(rec)
            traj.steps = k + 1
            stopped = stop is not None and stop(rec)
            if checkpoint is not None and (checkpoint.due(k + 1) or stopped or rec.last):
                _sync(recorders)  # the files it covers are on disk before the checkpoint
                checkpoint.save(k + 1, plant, controller, stop)
                restart = getattr(plant, "restart_point", None)
                if restart is not None:  # go on as a run resumed from here would (bit for bit)
                    restart()
            if progress is not None:
                progress.update(1)
            if stopped:
                status = LoopStatus.STOPPED
                break
    except ConvergenceError as exc:
        status, traj.message = LoopStatus.FAILED, str(exc)
    except KeyboardInterrupt:
        traj.status, traj.final_observation = LoopStatus.INTERRUPTED, rec.observation
        for r in recorders:
            r.finish(rec, LoopStatus.INTERRUPTED)
        raise
    except BaseException:
        # Another error ends the run: the files already handed to a writer thread are still
        # written, so that what is on disk is what a synchronous writer would have left.
        with contextlib.suppress(Exception):
            _sync(recorders)
        raise
    traj.status, traj.final_observation = status, rec.observation
    if traj.times[-1] != rec.time_s:
        traj._keep(rec)
    for r in recorders:
        r.finish(rec, status)
    return traj
