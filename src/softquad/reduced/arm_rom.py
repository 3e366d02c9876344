"""Reduced models of the PMSQ arm: build one (training runs, POD, ECSW) and the cached default.

`build_arm_rom(level, order, out)` runs the training set on the full FEM arm
(softquad.reduced.training), builds the reduced model (softquad.reduced.build) and writes the
model folder (softquad.reduced.model_file) with the snapshots beside it:

    DIR/rom.json, DIR/arrays.npz     the reduced model (docs/reduced.md, "File format")
    DIR/snapshots.npz                u (K, n_red) and the inputs of every snapshot (run index,
                                     time or load level, pressures Pa, frame acceleration m/s^2)

`default_rom(level, order)` returns the folder of the default model for that mesh, building it
on first use into the cache (like the meshes: $SOFTQUAD_CACHE_DIR/roms, else
~/.cache/softquad/roms), keyed by the full model's hash and the training and build settings.

`flight_rom(level, order)` is the model the flying arms use (softquad.quad.rom_arms): the
default training set plus the rotor tip-load runs (TrainingConfig.tip_levels), with ECSW fitted
on every snapshot (the default fits 60 spread over the set, which would leave out most of the
few tip-load states). The default model's cache entry is not touched; when it is there, its
snapshots are reused (the runs are deterministic, so they are the snapshots the default runs
would produce again) and only the tip-load runs are computed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, cast

import numpy as np

from softquad.errors import SceneError
from softquad.reduced.build import BuildConfig, build_reduced_model
from softquad.reduced.model_file import load_reduced_model, save_reduced_model
from softquad.reduced.system_hash import system_model_hash
from softquad.reduced.training import ArmSpec, TrainingConfig, collect_snapshots, training_runs

__all__ = [
    "FLIGHT_BUILD",
    "FLIGHT_TRAINING",
    "flight_rom",
    "DEFAULT_BUILD",
    "DEFAULT_BUILD_ORDER2",
    "default_build",
    "DEFAULT_TRAINING",
    "DEFAULT_TRAINING_ORDER2",
    "build_arm_rom",
    "cached_arm_rom",
    "default_rom",
    "default_training",
    "rom_cache_dir",
]

SNAPSHOTS = "snapshots.npz"
#: Training of the default model: see TrainingConfig (Pmax 90 kPa covers the coarse arm's
#: calibrated Pmax of 85.9 kPa, docs/arm-geometry.md).
DEFAULT_TRAINING = TrainingConfig()
DEFAULT_BUILD = BuildConfig()
#: Training of the default quadratic-tet (order 2) model: Pmax 60 kPa. The softer converged
#: arm calibrates to 44.9 kPa per scene value, so the paper's Pmax of 1.3 values is 58.4 kPa,
#: and its cavities pass a limit point (snap-through, no nearby equilibrium) at about 62 kPa
#: (issue 10): static training levels at 90 kPa would fail after four halvings each.
DEFAULT_TRAINING_ORDER2 = dataclasses.replace(DEFAULT_TRAINING, p_max_pa=60e3)


#: Build of the default order-2 model: POD to 1e-8 of the snapshot energy (51 modes on the
#: coarse arm) and the cavity walls' ECSW fit to 1e-3. Measured against the full FEM's static
#: equilibria (gravity, P0 in all cavities, the periodic extreme at 59.9 kPa), tip errors:
#: 14.2 / 4.7 / 8.2 % with the order-1 defaults (25 modes, walls 5e-3); 1.5 / 2.9 / 3.1 % with
#: POD 1e-8 alone; 1.5 / 1.0 / 1.0 % with the walls at 1e-3 too. The element fit at 2e-3 did
#: not help (the error was in the pressure load) and POD 1e-9 / 1e-10 (68 / 87 modes) were worse
#: at the extreme (4.5 / 2.6 %): benchmarks/rom_build_screen.py, docs/reduced.md, "The quadratic
#: arm's model".
DEFAULT_BUILD_ORDER2 = dataclasses.replace(DEFAULT_BUILD, pod_tolerance=1e-8, wall_tolerance=1e-3)


def default_training(order: int) -> TrainingConfig:
    """The default training set of the arm's default ROM at element order 1 or 2."""
    return DEFAULT_TRAINING_ORDER2 if int(order) == 2 else DEFAULT_TRAINING


def default_build(order: int) -> BuildConfig:
    """The default build settings of the arm's default ROM at element order 1 or 2."""
    return DEFAULT_BUILD_ORDER2 if int(order) == 2 else DEFAULT_BUILD


#: The flight ROM: the default set plus thrust up to 4 N (hover 2.45 N, 1.6x margin) in 4
#: levels, both couple signs, and the thrust with the left (2, 4) and right (1, 3) pairs at
#: Pmax/2 (module doc).
FLIGHT_TRAINING = dataclasses.replace(
    DEFAULT_TRAINING, tip_levels=4, tip_thrust_max_n=4.0, tip_pressure_patterns=((2, 4), (1, 3))
)
FLIGHT_BUILD = dataclasses.replace(DEFAULT_BUILD, ecsw_snapshots=100_000)


def rom_cache_dir() -> Path:
    """$SOFTQUAD_CACHE_DIR/roms, or ~/.cache/softquad/roms."""
    env = os.environ.get("SOFTQUAD_CACHE_DIR")
    return (Path(env).expanduser() if env else Path.home() / ".cache" / "softquad") / "roms"


def _arm_system(arm: ArmSpec):
    from softquad.arm.scene import build_arm_scene
    from softquad.system.system import System

    return System(build_arm_scene(level=arm.level, order=arm.order, materials=arm.materials).model)


def build_arm_rom(
    level: str = "coarse",
    order: int = 1,
    out: str | os.PathLike | None = None,
    materials: str = "paper",
    training: TrainingConfig = DEFAULT_TRAINING,
    build: BuildConfig = DEFAULT_BUILD,
    show_progress: bool = True,
    overwrite: bool = False,
) -> Path:
    """Train and build the reduced model of the single arm at (level, order); returns DIR."""
    from softquad.progress import progress

    if out is None:
        raise SceneError("build_arm_rom needs an output folder (out=DIR)")
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise SceneError(f"{out} exists and is not empty; choose another folder or pass overwrite")
    arm = ArmSpec(level, int(order), materials)
    t0 = time.perf_counter()
    bar = progress(
        len(training_runs(training)),
        f"ROM training runs ({level}, order {order})",
        unit="run",
        disable=not show_progress,
    )
    system = _arm_system(arm)
    model_hash = system_model_hash(system).total
    # model folders beside `out` (a cached_arm_rom root) and in the default cache
    roots = list(dict.fromkeys([out.resolve().parent, rom_cache_dir().resolve()]))
    snaps = _reuse_snapshots(arm, training, bar, model_hash, roots) or collect_snapshots(
        arm, training, progress=bar
    )
    bar.close()
    t_snap = time.perf_counter() - t0
    meta = {
        "arm": asdict(arm),
        "inputs": training.to_json(),
        "runs": snaps.runs,
        "snapshots": snaps.count,
        "integrator": {
            "kind": "implicit Euler (softquad.integrators.ImplicitEuler) and Static",
            "newton": "NewtonOptions()",
        },
        "offline_s": {"snapshots": round(t_snap, 2)},
    }
    t1 = time.perf_counter()
    rom = build_reduced_model(system, snaps.u, build, training=meta)
    rom.training["offline_s"]["pod_ecsw"] = round(time.perf_counter() - t1, 2)
    save_reduced_model(out, rom, overwrite=True)
    from softquad.files import atomic_path

    with atomic_path(out / SNAPSHOTS) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **cast(dict[str, Any], snaps.arrays()))
    return out


def _settings_key(arm: ArmSpec, training: TrainingConfig, build: BuildConfig) -> str:
    blob = json.dumps(
        {"arm": asdict(arm), "training": training.to_json(), "build": asdict(build)}, sort_keys=True
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def cached_arm_rom(
    root: str | os.PathLike,
    level: str = "coarse",
    order: int = 1,
    materials: str = "paper",
    training: TrainingConfig = DEFAULT_TRAINING,
    build: BuildConfig = DEFAULT_BUILD,
    show_progress: bool = True,
) -> Path:
    """The reduced model of the arm at (level, order) with these settings under `root`, built
    on first use; keyed by the model hash and the settings. Returns its folder."""
    arm = ArmSpec(level, int(order), materials)
    h = system_model_hash(_arm_system(arm))
    path = Path(root) / f"arm-{level}-o{order}-{h.total[:16]}-{_settings_key(arm, training, build)}"
    if (path / "rom.json").is_file():
        try:
            load_reduced_model(path, expected_hash=h)
            return path
        except SceneError:
            pass  # corrupt or stale: rebuild below
    if show_progress:
        print(f"building the reduced model of the {level} arm (order {order}) into {path} ...", flush=True)
    return build_arm_rom(level, order, path, materials, training, build, show_progress, overwrite=True)


def default_rom(
    level: str = "coarse", order: int = 1, materials: str = "paper", show_progress: bool = True
) -> Path:
    """The default reduced model of the arm at (level, order): built on first use (minutes of
    full FEM runs, with a progress bar) and cached in rom_cache_dir(), keyed by the model hash
    and the default settings (default_training(order), default_build(order)). Returns its
    folder."""
    return cached_arm_rom(
        rom_cache_dir(),
        level,
        order,
        materials,
        training=default_training(order),
        build=default_build(order),
        show_progress=show_progress,
    )


def flight_rom(
    level: str = "coarse", order: int = 1, materials: str = "paper", show_progress: bool = True
) -> Path:
    """The flight arms' reduced model (module doc), built on first use and cached like the
    default; returns its folder."""
    return cached_arm_rom(
        rom_cache_dir(), level, order, materials, FLIGHT_TRAINING, FLIGHT_BUILD, show_progress=show_progress
    )


def _cached_snapshots(arm: ArmSpec, training: TrainingConfig, model_hash: str, roots: list[Path]):
    """The snapshots (and run records) of a model folder under one of `roots` for this arm's
    full model (hash) with exactly this training, whatever its build settings; None if none."""
    from softquad.reduced.training import Snapshots

    key = json.dumps({"arm": asdict(arm), "training": training.to_json()}, sort_keys=True)
    pattern = f"arm-{arm.level}-o{arm.order}-{model_hash[:16]}-*"
    for folder in [f for root in roots for f in sorted(root.glob(pattern))]:
        meta_file = folder / "rom.json"
        if not (meta_file.is_file() and (folder / SNAPSHOTS).is_file()):
            continue
        meta = json.loads(meta_file.read_text()).get("training", {})
        if json.dumps({"arm": meta.get("arm"), "training": meta.get("inputs")}, sort_keys=True) != key:
            continue
        with np.load(folder / SNAPSHOTS) as old:
            return Snapshots(
                u=old["u"].copy(),
                run=old["run"].copy(),
                time_s=old["time_s"].copy(),
                pressures_pa=old["pressures_pa"].copy(),
                acceleration_mps2=old["acceleration_mps2"].copy(),
                runs=list(meta.get("runs", [])),
            )
    return None


def _reuse_snapshots(arm: ArmSpec, training: TrainingConfig, bar, model_hash: str, roots: list[Path]):
    """Snapshots from the cache instead of full FEM runs (they are deterministic): those of a
    cached model with the same training (only the build settings differ: a new POD or ECSW
    tolerance does not rerun the FEM); else, with tip-load runs, those of the same training
    without them plus the tip-load runs; None when neither is cached."""
    same = _cached_snapshots(arm, training, model_hash, roots)
    if same is not None:
        bar.update(len(training_runs(training)))
        return same
    if not training.tip_levels:
        return None
    from softquad.reduced.training import Snapshots

    old = _cached_snapshots(arm, dataclasses.replace(training, tip_levels=0), model_hash, roots)
    if old is None:
        return None
    tips = collect_snapshots(arm, training, progress=bar, kinds={"tip"})
    return Snapshots(
        u=np.concatenate([old.u, tips.u]),
        run=np.concatenate([old.run, tips.run]),
        time_s=np.concatenate([old.time_s, tips.time_s]),
        pressures_pa=np.concatenate([old.pressures_pa, tips.pressures_pa]),
        acceleration_mps2=np.concatenate([old.acceleration_mps2, tips.acceleration_mps2]),
        runs=old.runs + tips.runs,
    )
