"""Training runs of the full FEM arm: the snapshots a reduced model is built from.

The training set (TrainingConfig; every number is recorded in the model file) is
  1. gravity: the static equilibrium of the unactuated arm;
  2. static sweeps: for each pressure pattern (each cavity alone, the left pair 2+4, the right
     pair 1+3, the upper pair 3+4, the lower pair 1+2, all four) the equilibria at
     p = k/n Pmax, k = 1..n, each started from the previous one (continuation);
     (an increment whose solve fails is halved, up to four times);
  3. random smooth pressure sequences: implicit Euler from the gravity equilibrium, the four
     pressures independent, each a monotone cubic (PCHIP) through knots drawn uniformly in
     [0, Pmax] every knot_s seconds (starting at 0 Pa), so they stay in [0, Pmax];
  4. flying-hub sequences: the same with, in addition, a uniform body acceleration of the arm
     frame (Control.frame.linear_acceleration, loads.py: M (g - a)), each component a PCHIP
     through knots uniform in [-a_max, a_max];
  5. rotor tip loads (off by default, `tip_levels` = 0; the flight ROM, softquad.reduced.arm_rom,
     turns them on): static equilibria under a follower thrust T along the deformed tip axis and
     the drag couple +-(k_Q/k_T) T about it on the spine's tip face (the rotor loads of
     softquad.quad.fem_arms), T = k/n T_max, k = 1..n, by continuation from the gravity
     equilibrium, once per couple sign, and once more per `tip_pressure_patterns` entry with
     those cavities at Pmax/2 applied together with the thrust.
Runs are spread over `workers` processes (default 2 where there are 2 cores): on the 2-core
development machine the coarse training set took 487 s with 2 workers against 888 s of
per-run wall time (1.8x; loaded machine, provisional). The results do not depend on it.
The random numbers come from numpy's PCG64 seeded with `seed`, one stream per run (seed, run
index), so a run's inputs do not depend on how runs are spread over worker processes.
A run whose FEM step fails keeps the snapshots it has, and the failure is recorded.

Snapshots are the reduced (constrained) unknowns u of the full model after every static solve
and every time step, with the inputs that produced them.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from softquad.errors import ConvergenceError, SceneError

__all__ = ["RunSpec", "Snapshots", "TrainingConfig", "collect_snapshots", "training_runs"]

#: Static sweep patterns: which cavities (1..4) are pressurised together.
STATIC_PATTERNS: tuple[tuple[int, ...], ...] = (
    (1,),
    (2,),
    (3,),
    (4,),
    (2, 4),
    (1, 3),
    (3, 4),
    (1, 2),
    (1, 2, 3, 4),
)


@dataclass(frozen=True)
class TrainingConfig:
    """What the full model is run on (module doc). Pressures in Pa, times in s, m/s^2."""

    p_max_pa: float = 90e3
    seed: int = 0
    static_levels: int = 3
    static_patterns: tuple[tuple[int, ...], ...] = STATIC_PATTERNS
    n_sequences: int = 4
    sequence_s: float = 3.0
    knot_s: float = 0.5
    dt_s: float = 0.05
    n_hub_sequences: int = 1
    hub_acceleration_mps2: float = 5.0
    workers: int = field(default_factory=lambda: min(2, os.cpu_count() or 1))
    tip_levels: int = 0  # rotor tip-load runs (module doc, item 5); 0: none
    tip_thrust_max_n: float = 4.0
    tip_torque_ratio_m: float = 0.0131  # k_Q / k_T of the PMSQ rotor (docs/flight.md)
    tip_pressure_patterns: tuple[tuple[int, ...], ...] = ()

    def __post_init__(self) -> None:
        positive = ("p_max_pa", "sequence_s", "knot_s", "dt_s")
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise SceneError(f"training config: {name} = {v!r} must be a positive number")
        for name in ("static_levels", "n_sequences", "n_hub_sequences"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 0):
                raise SceneError(f"training config: {name} = {v!r} must be an integer >= 0")
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise SceneError(f"training config: workers = {self.workers!r} must be an integer >= 1")
        if self.hub_acceleration_mps2 < 0:
            raise SceneError("training config: hub_acceleration_mps2 must be >= 0 m/s^2")
        for pat in (*self.static_patterns, *self.tip_pressure_patterns):
            if not pat or any(c not in (1, 2, 3, 4) for c in pat):
                raise SceneError(f"training config: pressure pattern {pat!r} must name cavities 1..4")
        object.__setattr__(self, "static_patterns", tuple(tuple(p) for p in self.static_patterns))
        object.__setattr__(self, "tip_pressure_patterns", tuple(tuple(p) for p in self.tip_pressure_patterns))
        if not (isinstance(self.tip_levels, int) and self.tip_levels >= 0):
            raise SceneError(f"training config: tip_levels = {self.tip_levels!r} must be an integer >= 0")
        if not (np.isfinite(self.tip_thrust_max_n) and self.tip_thrust_max_n > 0):
            raise SceneError("training config: tip_thrust_max_n must be a positive force in N")
        if not np.isfinite(self.tip_torque_ratio_m):
            raise SceneError("training config: tip_torque_ratio_m must be a finite length in m")

    def to_json(self) -> dict[str, Any]:
        """The settings that define the training set (workers does not change it)."""
        d = asdict(self)
        d.pop("workers")
        d["static_patterns"] = [list(p) for p in self.static_patterns]
        if self.tip_levels == 0:  # no tip runs: the settings (and the cache keys) of before
            for k in ("tip_levels", "tip_thrust_max_n", "tip_torque_ratio_m", "tip_pressure_patterns"):
                d.pop(k)
        else:
            d["tip_pressure_patterns"] = [list(p) for p in self.tip_pressure_patterns]
        return d


@dataclass(frozen=True)
class RunSpec:
    """One training run: kind "gravity" | "static" | "sequence" | "hub"; index is its number
    within the training set (its random stream)."""

    kind: str
    index: int
    pattern: tuple[int, ...] = ()
    sign: int = 1  # "tip": the sign of the drag couple


@dataclass
class Snapshots:
    """u (K, n_red) and per snapshot: run index, time or load level (s or Pa), pressures
    (K, 4) Pa, frame acceleration (K, 3) m/s^2."""

    u: np.ndarray
    run: np.ndarray
    time_s: np.ndarray
    pressures_pa: np.ndarray
    acceleration_mps2: np.ndarray
    runs: list[dict[str, Any]] = field(default_factory=list)  # per run: kind, count, failure, wall_s

    @property
    def count(self) -> int:
        return len(self.u)

    def arrays(self) -> dict[str, np.ndarray]:
        return {
            "u": self.u,
            "run": self.run,
            "time_s": self.time_s,
            "pressures_pa": self.pressures_pa,
            "acceleration_mps2": self.acceleration_mps2,
        }


def training_runs(cfg: TrainingConfig) -> list[RunSpec]:
    runs = [RunSpec("gravity", 0)]
    runs += [
        RunSpec("static", len(runs) + i, p) for i, p in enumerate(cfg.static_patterns) if cfg.static_levels
    ]
    runs += [RunSpec("sequence", len(runs) + i) for i in range(cfg.n_sequences)]
    runs += [RunSpec("hub", len(runs) + i) for i in range(cfg.n_hub_sequences)]
    if cfg.tip_levels:
        tips = [((), 1), ((), -1)] + [(p, 1) for p in cfg.tip_pressure_patterns]
        runs += [RunSpec("tip", len(runs) + i, p, sg) for i, (p, sg) in enumerate(tips)]
    return runs


def smooth_random(rng: np.random.Generator, duration_s: float, knot_s: float, low, high, start=None):
    """A PCHIP through knots every knot_s (uniform in [low, high] per channel; the first knot
    `start`): returns f(t) -> (channels,), which stays within [low, high]."""
    from scipy.interpolate import PchipInterpolator

    low = np.asarray(low, float)
    high = np.asarray(high, float)
    n = int(np.ceil(duration_s / knot_s)) + 1
    t = np.arange(n) * knot_s
    v = rng.uniform(low, high, size=(n, len(low)))
    if start is not None:
        v[0] = start
    return PchipInterpolator(t, v, axis=0, extrapolate=True)


# ----------------------------------------------------------------------------- running
@dataclass(frozen=True)
class ArmSpec:
    """How a worker builds the arm plant (a picklable description)."""

    level: str = "coarse"
    order: int = 1
    materials: str = "paper"

    def plant(self):
        from softquad.arm.scene import build_arm_scene
        from softquad.plants.fem import FemArmPlant

        return FemArmPlant(build_arm_scene(level=self.level, order=self.order, materials=self.materials))


_WORKER: dict[str, Any] = {}


def _worker_plant(arm: ArmSpec):
    key = (arm.level, arm.order, arm.materials)
    if _WORKER.get("key") != key:
        from softquad._threads import configure_threads

        plant = arm.plant()
        configure_threads(plant.system.dofmap.n_reduced)
        _WORKER.update(key=key, plant=plant, gravity=None, tip_system=None)
    if _WORKER["gravity"] is None:
        _WORKER["gravity"] = _WORKER["plant"].equilibrium(load_steps=2)
    return _WORKER["plant"], _WORKER["gravity"]


def run_one(arm: ArmSpec, cfg: TrainingConfig, spec: RunSpec) -> dict[str, Any]:
    """Run one training run on this process's plant; returns its snapshot arrays and record."""
    from softquad.model.state import Control, FrameMotion, State

    t0 = time.perf_counter()
    plant, gravity = _worker_plant(arm)
    sys_ = plant.system
    rng = np.random.Generator(np.random.PCG64([cfg.seed, spec.index]))
    us, ts, ps, acc = [], [], [], []
    failure = ""

    def keep(state, t, p, a):
        us.append(sys_.reduced(state.positions))
        ts.append(t)
        ps.append(np.array(p, float))
        acc.append(np.array(a, float))

    try:
        if spec.kind == "gravity":
            keep(gravity, 0.0, np.zeros(4), np.zeros(3))
        elif spec.kind == "static":
            # Continuation in pressure; an increment that fails is halved (at most 4 times),
            # as in softquad.experiments.calibration. Every converged level is a snapshot.
            state, level = gravity, 0.0
            mask = np.zeros(4)
            mask[[c - 1 for c in spec.pattern]] = 1.0
            for k in range(1, cfg.static_levels + 1):
                target = k / cfg.static_levels * cfg.p_max_pa
                step, halvings = target - level, 0
                while level < target:
                    trial = min(level + step, target)
                    try:
                        state = plant.equilibrium(trial * mask, initial=state)
                    except ConvergenceError:
                        halvings += 1
                        if halvings > 4:
                            raise
                        step *= 0.5
                        continue
                    level = trial
                    keep(state, level, level * mask, np.zeros(3))
        elif spec.kind == "tip":
            _tip_run(plant, gravity, cfg, spec, keep)
        else:
            pressure = smooth_random(
                rng, cfg.sequence_s, cfg.knot_s, np.zeros(4), np.full(4, cfg.p_max_pa), 0.0
            )
            hub = None
            if spec.kind == "hub":
                amax = cfg.hub_acceleration_mps2
                hub = smooth_random(rng, cfg.sequence_s, cfg.knot_s, np.full(3, -amax), np.full(3, amax), 0.0)
            plant.reset(State(gravity.positions, np.zeros_like(gravity.velocities), 0.0))
            n = int(round(cfg.sequence_s / cfg.dt_s))
            for k in range(1, n + 1):
                t = k * cfg.dt_s
                p = np.clip(pressure(t), 0.0, cfg.p_max_pa)
                a = np.zeros(3) if hub is None else hub(t)
                frame = None if hub is None else FrameMotion(linear_acceleration=a)
                plant.step(Control(p, frame=frame), cfg.dt_s)
                keep(plant.state, t, p, a)
    except ConvergenceError as exc:
        failure = str(exc).splitlines()[0][:300]
    n_red = sys_.dofmap.n_reduced
    return {
        "u": np.array(us).reshape(-1, n_red),
        "time_s": np.array(ts, float),
        "pressures_pa": np.array(ps, float).reshape(-1, 4),
        "acceleration_mps2": np.array(acc, float).reshape(-1, 3),
        "record": {
            "kind": spec.kind,
            "index": spec.index,
            "pattern": list(spec.pattern),
            "snapshots": len(us),
            "failure": failure,
            "wall_s": round(time.perf_counter() - t0, 3),
        },
    }


def _tip_system(plant):
    """The arm's System with the rotor's follower thrust and drag couple on the spine's tip
    face (as softquad.quad.fem_arms builds them), cached per worker."""
    if _WORKER.get("tip_system") is None:
        from softquad.physics.follower import FollowerForceTerm
        from softquad.quad.fem_arms import tip_face_nodes
        from softquad.quad.follower_couple import FollowerCoupleTerm
        from softquad.system.system import System

        model = plant.system.model
        nodes, pairs = tip_face_nodes(model, model.probes[0])
        terms = [
            FollowerForceTerm("tip_thrust", 0, nodes, pairs),
            FollowerCoupleTerm("tip_drag", 1, nodes, pairs),
        ]
        _WORKER["tip_system"] = System(model, extra_terms=terms)
    return _WORKER["tip_system"]


def _tip_run(plant, gravity, cfg: TrainingConfig, spec: RunSpec, keep) -> None:
    """Item 5 of the module doc: continuation in the thrust (an increment that fails is halved,
    at most 4 times); every converged level is a snapshot (its time_s column holds T in N)."""
    from softquad.integrators import Static
    from softquad.model.state import Control

    system = _tip_system(plant)
    solver = Static(1)
    mask = np.zeros(4)
    mask[[c - 1 for c in spec.pattern]] = 0.5 * cfg.p_max_pa
    state, level = gravity, 0.0
    for k in range(1, cfg.tip_levels + 1):
        target = k / cfg.tip_levels * cfg.tip_thrust_max_n
        step, halvings = target - level, 0
        while level < target:
            trial = min(level + step, target)
            s = trial / cfg.tip_thrust_max_n
            loads = np.array([trial, spec.sign * cfg.tip_torque_ratio_m * trial])
            new, report = solver.step(system, state, Control(s * mask, loads), 0.0)
            if not report.ok:
                halvings += 1
                if halvings > 4:
                    report.raise_for_status()
                step *= 0.5
                continue
            state, level = new, trial
            keep(state, level, s * mask, np.zeros(3))


def collect_snapshots(arm: ArmSpec, cfg: TrainingConfig, progress=None, kinds=None) -> Snapshots:
    """Run every training run (in `cfg.workers` processes when > 1) and gather the snapshots.
    progress: an object with update(n) (softquad.progress) or None; kinds: run only the runs
    of these kinds (e.g. {"tip"}; their indices stay those of the whole set)."""
    runs = [r for r in training_runs(cfg) if kinds is None or r.kind in kinds]
    results: list[dict[str, Any]] = []
    if cfg.workers == 1:
        for spec in runs:
            results.append(run_one(arm, cfg, spec))
            if progress is not None:
                progress.update(1)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        from softquad.sweep.execute import limit_threads

        # spawn: MKL / OpenMP state in a forked child is not safe once the parent has used it.
        # One thread per pool in each worker: the parallelism is across runs (softquad._threads).
        ctx = mp.get_context("spawn")
        with ProcessPoolExecutor(cfg.workers, mp_context=ctx, initializer=limit_threads) as pool:
            futures = [pool.submit(run_one, arm, cfg, spec) for spec in runs]
            for fut in as_completed(futures):
                results.append(fut.result())
                if progress is not None:
                    progress.update(1)
        results.sort(key=lambda r: r["record"]["index"])
    u = np.concatenate([r["u"] for r in results])
    return Snapshots(
        u=u,
        run=np.concatenate([np.full(len(r["u"]), r["record"]["index"]) for r in results]),
        time_s=np.concatenate([r["time_s"] for r in results]),
        pressures_pa=np.concatenate([r["pressures_pa"] for r in results]),
        acceleration_mps2=np.concatenate([r["acceleration_mps2"] for r in results]),
        runs=[r["record"] for r in results],
    )
