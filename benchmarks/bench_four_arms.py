"""Four arms on the fixed frame (the --arms 4 scene) against one: CPU time per converged step.

    python benchmarks/bench_four_arms.py N_ARMS LEVEL STEPS     # e.g. 1 paper 4, then 4 paper 3

bench_step's scenario (gravity, 20 kPa in cavities 2 and 4 of every arm, then +1 kPa per
dt = 0.01 s implicit Euler step), one warm-up step, then STEPS timed steps: process CPU and wall
ms per step, the factorisations of each step, the peak resident memory. Run each arm count in
its own process (clean peak memory).
"""
import resource
import sys
import time

import numpy as np
from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.config import ExperimentConfig
from softquad.model.state import Control

n_arms = int(sys.argv[1]); level = sys.argv[2]; steps = int(sys.argv[3])
plant = build_arm_plant(ExperimentConfig(level=level, n_arms=n_arms))
p1 = np.array([0.0, 20e3, 0.0, 20e3])
p = np.tile(p1, n_arms)
plant.reset(plant.equilibrium(p, load_steps=2))
plant.step(Control(p + 1e3), 0.01)  # warm-up
cpu, wall, facts = [], [], []
for k in range(steps):
    c0, w0 = time.process_time(), time.perf_counter()
    plant.step(Control(p + (k + 2) * 1e3), 0.01)
    cpu.append(time.process_time() - c0); wall.append(time.perf_counter() - w0)
    rep = getattr(plant, "last_report", None)
    facts.append(getattr(rep, "factorizations", np.nan))
print(f"n_arms={n_arms} level={level} "
      f"cpu_ms_per_step={1e3*np.mean(cpu):.0f} (min {1e3*min(cpu):.0f}) wall_ms={1e3*np.mean(wall):.0f} "
      f"factorizations={facts} peak_MB={resource.getrusage(resource.RUSAGE_SELF).ru_maxrss/1024:.0f}")
