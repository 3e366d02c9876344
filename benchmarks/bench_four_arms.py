"""Four arms on the fixed frame (the --arms 4 scene) against one: CPU time per converged step.

    python benchmarks/bench_four_arms.py N_ARMS LEVEL STEPS     # e.g. 1 paper 4, then 4 paper 3

bench_step's scenario (gravity, 20 kPa in cavities 2 and 4 of every arm, then +1 kPa per
dt = 0.01 s implicit Euler step), one warm-up step, then STEPS timed steps: process CPU and wall
ms per step (mean, and the median and each step's wall time: the first timed step after the
warm-up measured slower, more so with four arms), the factorisations of each step, the peak
resident memory. Run each arm count in its own process (clean peak memory).
"""

from __future__ import annotations

import resource
import sys
import time

import numpy as np

from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.config import ExperimentConfig
from softquad.model.state import Control


def main(n_arms: int, level: str, steps: int) -> None:
    plant = build_arm_plant(ExperimentConfig(level=level, n_arms=n_arms))
    p = np.tile([0.0, 20e3, 0.0, 20e3], n_arms)
    plant.reset(plant.equilibrium(p, load_steps=2))
    plant.step(Control(p + 1e3), 0.01)  # warm-up: numba compilation, PARDISO analysis
    cpu, wall, factorizations = [], [], []
    for k in range(steps):
        c0, w0 = time.process_time(), time.perf_counter()
        plant.step(Control(p + (k + 2) * 1e3), 0.01)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
        factorizations.append(getattr(plant.last_report, "factorizations", None))
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"n_arms={n_arms} level={level} cpu_ms_per_step={1e3 * np.mean(cpu):.0f} "
        f"(min {1e3 * min(cpu):.0f}) wall_ms={1e3 * np.mean(wall):.0f} "
        f"(median {1e3 * np.median(wall):.0f}, each {[round(1e3 * w) for w in wall]}) "
        f"factorizations={factorizations} peak_MB={peak_mb:.0f}"
    )


if __name__ == "__main__":
    main(int(sys.argv[1]), sys.argv[2], int(sys.argv[3]))
