"""The discretisation check of a reproduction: the arm's static response at mesh levels and
element orders around the one the run uses (paper experiments inherit its error).

For each (level, order): the number of unknowns, the gravity tip sag and the lateral tip
displacement with cavities 2 and 4 (the paper's left pair) at LATERAL_PRESSURE_PA, static, from
the gravity equilibrium. The report states how far the run's discretisation is from the next
finer level (the issue's bar: 2 %). Results are written to convergence.json as each case ends,
so an interrupted run keeps them.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from softquad.arm.geometry import LEFT_CAVITIES
from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.config import ExperimentConfig
from softquad.files import write_json

__all__ = ["LATERAL_PRESSURE_PA", "ConvergenceCase", "convergence_cases", "run_convergence"]

#: The lateral load of the check: cavities 2 and 4 at 30 kPa (what docs/arm-geometry.md uses).
LATERAL_PRESSURE_PA = 30e3
LEVELS = ("tiny", "coarse", "medium", "paper")


@dataclass(frozen=True)
class ConvergenceCase:
    level: str
    order: int
    unknowns: int
    gravity_tip_m: tuple[float, float, float]
    lateral_tip_m: tuple[float, float, float]
    wall_s: float


def _vec3(v) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


def convergence_cases(config: ExperimentConfig) -> list[tuple[str, int]]:
    """The run's (level, order), the other order at its level, and the next finer level at the
    run's order (when there is one)."""
    cases = [(config.level, config.order), (config.level, 3 - config.order)]
    if config.level in LEVELS and LEVELS.index(config.level) + 1 < len(LEVELS):
        cases.append((LEVELS[LEVELS.index(config.level) + 1], config.order))
    return cases


def _solve(config: ExperimentConfig, level: str, order: int) -> ConvergenceCase:
    t0 = time.perf_counter()
    # The full FEM whatever the run's plant: this is the check of the discretisation itself.
    plant = build_arm_plant(replace(config, level=level, order=order, n_arms=1, plant="fem", rom=None))
    g = plant.equilibrium(load_steps=2)
    p = np.zeros(4)
    p[[c - 1 for c in LEFT_CAVITIES]] = LATERAL_PRESSURE_PA
    lat = plant.equilibrium(p, initial=g, load_steps=3)
    return ConvergenceCase(
        level,
        order,
        int(plant.system.dofmap.n_reduced),
        _vec3(plant.tip_displacements(g)[0]),
        _vec3(plant.tip_displacements(lat)[0]),
        time.perf_counter() - t0,
    )


def run_convergence(config: ExperimentConfig, path: Path, log=print) -> list[dict]:
    """Solve the cases of convergence_cases(config), resuming from `path` (convergence.json)."""
    path = Path(path)
    done = json.loads(path.read_text()) if path.exists() else []
    have = {(c["level"], c["order"]) for c in done}
    for level, order in convergence_cases(config):
        if (level, order) in have:
            continue
        case = asdict(_solve(config, level, order))
        done.append(case)
        write_json(path, done)
        log(
            f"  {level} tet{4 if order == 1 else 10}: {case['unknowns']} unknowns, sag "
            f"{case['gravity_tip_m'][2] * 1e3:.3f} mm, lateral {case['lateral_tip_m'][1] * 1e3:.2f} mm"
        )
    return done


def relative_gap(a: dict, b: dict) -> float:
    """|tip_a - tip_b| / |tip_b| over the gravity and lateral tips (the larger of the two)."""
    gaps = []
    for key in ("gravity_tip_m", "lateral_tip_m"):
        ta, tb = np.asarray(a[key]), np.asarray(b[key])
        gaps.append(float(np.linalg.norm(ta - tb) / np.linalg.norm(tb)))
    return max(gaps)
