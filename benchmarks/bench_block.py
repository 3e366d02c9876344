"""Benchmark: a soft block with an air cavity, implicit Euler under gravity and cavity pressure.

    python benchmarks/bench_block.py                      # 27k tets, both policies, 20 steps
    python benchmarks/bench_block.py --mesh-size 0.004 --steps 10   # a quick run (about 2.7k tets)
    python benchmarks/bench_block.py --policy held        # ImplicitEuler() only
    python benchmarks/bench_block.py --cli --workdir /tmp/block   # `softquad solve`, the same block

The problem: the examples/cantilever_cavity geometry in metres (a 100 x 20 x 20 mm silicone
block clamped at x = 0, with a closed 70 x 10 x 6 mm cavity above its mid-plane), linear tets
of gmsh size --mesh-size (1.86 mm: 27,661 tets, 6,471 nodes), Stable Neo-Hookean mu = 0.1 MPa,
lambda = 0.9 MPa, 1080 kg/m^3, gravity -z, dt = 10 ms from rest, the cavity pressure rising by
0.4 kPa per step (20 kPa in 0.5 s). This is the issue-11 block ("a 27k-tet block, gravity plus
cavity pressure, implicit Euler, dt = 10 ms").

Policies (each on a fresh System, the same steps; the first step is not timed: numba
compilation, PARDISO's analysis):
  held:     ImplicitEuler(), the library default: the factorisation held across steps
            (solvers.newton.HOLD_ACROSS_STEPS, acceleration predictor);
  per-step: ImplicitEuler(newton=NewtonOptions()), one float64 factorisation per step (the
            default before session 9).
With --cli the same problem runs as a scene file through `softquad solve` (a VTU and CSV rows
every step, as the scene default writes them), a 5-step and a 30-step run per policy
(`[solve] hold_factor = true | false`); the figure is the slope of the process wall time, so
start-up and set-up cancel.
Printed: one JSON line per policy (wall and CPU ms per step, Newton iterations and
factorisations per step, the tip displacement), then the largest difference of the final
node positions between the policies relative to the largest displacement (the two solve the
same problem to the Newton tolerance, |g| <= 1e-7 of the force scale).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

LENGTH_M, WIDTH_M, HEIGHT_M = 0.1, 0.02, 0.02
CAVITY_M = (0.07, 0.01, 0.006)
CAVITY_CENTER_M = (0.05, 0.01, 0.013)
MU_PA, LAMBDA_PA, DENSITY = 1.0e5, 9.0e5, 1080.0
DT_S = 0.01
PRESSURE_RATE_PA_S = 4.0e4  # 0.4 kPa per 10 ms step


def build_system(mesh_size_m: float):
    from softquad.materials import StableNeoHookean
    from softquad.mesh.generate import block_with_cavity
    from softquad.model.model import Body, Cavity, Fixed, MaterialAssignment, Model
    from softquad.system import System

    mesh = block_with_cavity(
        (LENGTH_M, WIDTH_M, HEIGHT_M), CAVITY_M, mesh_size_m, cavity_center=CAVITY_CENTER_M
    )
    law = StableNeoHookean(MU_PA, LAMBDA_PA)
    model = Model(
        bodies=(Body("block", mesh, (MaterialAssignment(law, DENSITY),)),),
        fixed=(Fixed("block", mesh.node_sets["x_min"]),),
        cavities=(Cavity("cavity", "block", "cavity"),),
        gravity=np.array([0.0, 0.0, -9.81]),
    )
    return System(model), mesh


def run_policy(policy: str, mesh_size_m: float, steps: int) -> tuple[dict, np.ndarray]:
    from softquad.integrators import ImplicitEuler
    from softquad.model.state import Control
    from softquad.solvers.newton import NewtonOptions

    t0 = time.perf_counter()
    system, mesh = build_system(mesh_size_m)
    setup_s = time.perf_counter() - t0
    integrator = ImplicitEuler() if policy == "held" else ImplicitEuler(newton=NewtonOptions())
    state = system.rest_state()
    tip = mesh.node_sets["x_max"]
    rows = []
    for k in range(steps + 1):
        p = np.array([PRESSURE_RATE_PA_S * DT_S * (k + 1)])
        t, cpu = time.perf_counter(), time.process_time()
        state, report = integrator.step(system, state, Control(p), DT_S)
        report.raise_for_status()
        if k:  # the first step compiles and analyses
            rows.append(
                (time.perf_counter() - t, time.process_time() - cpu, report.iterations, report.factorizations)
            )
    a = np.array(rows)
    u = state.positions - system.rest_positions
    return (
        {
            "policy": policy,
            "tets": int(mesh.n_tets),
            "unknowns": int(system.dofmap.n_reduced),
            "setup_s": setup_s,
            "steps": steps,
            "ms_per_step": 1e3 * a[:, 0].mean(),
            "ms_per_step_median": 1e3 * float(np.median(a[:, 0])),
            "cpu_ms_per_step": 1e3 * a[:, 1].mean(),
            "newton_iterations_per_step": a[:, 2].mean(),
            "factorizations_per_step": a[:, 3].mean(),
            "tip_uz_mm": 1e3 * float(u[tip, 2].mean()),
            "load_average": os.getloadavg()[0],
        },
        u,
    )


SCENE = """
[mesh]
file = "block.msh"
unit = "m"
element = "tet4"

[[material]]
region = "*"
law = "stable_neo_hookean"
mu = {mu}
lambda = {lam}
density = {density}

[[fixed]]
group = "x_min"

[gravity]
acceleration = [0.0, 0.0, -9.81]

[[pressure]]
surface = "cavity"
times = [0.0, 0.5]
values = [0.0, 2.0e4]

[solve]
kind = "dynamic"
dt = {dt}
duration = {duration}
hold_factor = {hold}
"""


def run_cli(mesh_size_m: float, workdir: str) -> None:
    """`softquad solve` on the block: the slope between a 5-step and a 30-step run."""
    import subprocess
    import sys
    from pathlib import Path

    from softquad.mesh.writers import write_mesh

    work = Path(workdir)
    work.mkdir(parents=True, exist_ok=True)
    _, mesh = build_system(mesh_size_m)
    write_mesh(work / "block.msh", mesh, unit="m")
    for hold in ("true", "false"):
        wall = {}
        for steps in (5, 30):
            scene = work / f"block_{hold}_{steps}.toml"
            text = SCENE.format(
                mu=MU_PA, lam=LAMBDA_PA, density=DENSITY, dt=DT_S, duration=steps * DT_S, hold=hold
            )
            scene.write_text(text)
            t = time.perf_counter()
            out = work / scene.stem
            cmd = [sys.executable, "-m", "softquad", "solve", str(scene), "--out", str(out), "-q"]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
            wall[steps] = time.perf_counter() - t
        row = {
            "cli": "softquad solve",
            "hold_factor": hold == "true",
            "tets": int(mesh.n_tets),
            "wall_s_5_steps": wall[5],
            "wall_s_30_steps": wall[30],
            "ms_per_step": 1e3 * (wall[30] - wall[5]) / 25,
        }
        print(json.dumps(row), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--mesh-size", type=float, default=0.00186, help="gmsh element size (m)")
    ap.add_argument("--steps", type=int, default=20, help="timed steps (after one untimed)")
    ap.add_argument("--policy", choices=("held", "per-step", "both"), default="both")
    ap.add_argument("--cli", action="store_true", help="time `softquad solve` on the block instead")
    ap.add_argument("--workdir", default="bench_block_runs", help="with --cli: mesh, scenes, outputs")
    args = ap.parse_args()
    when = time.strftime("%Y-%m-%d %H:%M")
    print(f"# {platform.machine()} {platform.processor()}, Python {platform.python_version()}, {when}")
    if args.cli:
        run_cli(args.mesh_size, args.workdir)
        return
    finals = {}
    policies = ("held", "per-step") if args.policy == "both" else (args.policy,)
    for policy in policies:
        row, finals[policy] = run_policy(policy, args.mesh_size, args.steps)
        print(json.dumps(row), flush=True)
    if len(finals) == 2:  # final displacements
        scale = np.abs(finals["per-step"]).max()
        diff = np.abs(finals["held"] - finals["per-step"]).max()
        print(json.dumps({"final_positions_max_difference_relative": float(diff / scale)}))


if __name__ == "__main__":
    main()
