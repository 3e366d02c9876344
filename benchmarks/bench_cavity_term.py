"""Cost of the cavity pressure term alone (CavityPressureTerm.evaluate), per evaluation.

    python benchmarks/bench_cavity_term.py [--level paper] [--order 1] [--repeats 30] [--numpy]

Builds the arm (meshes from the cache, SOFTQUAD_CACHE_DIR), perturbs the rest shape by 0.1 mm
noise, sets the cavities to 20 / 10 / 5 / 0 kPa and times the term's gradient evaluation
(order 1) and its evaluation with the Hessian (order 2): median and minimum over the repeats
(the first three dropped: numba loads its cached code on the first call). --numpy times the
NumPy reference path instead of the compiled kernels (softquad.physics.pressure_kernels).
Timings on a shared machine are provisional.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--level", default="paper", help="arm mesh level (default paper)")
    p.add_argument(
        "--order", type=int, default=1, choices=(1, 2), help="1: tet4 (tri3 walls), 2: tet10 (tri6)"
    )
    p.add_argument("--repeats", type=int, default=30)
    p.add_argument("--numpy", action="store_true", help="time the NumPy reference path")
    args = p.parse_args(argv)

    from softquad.arm.scene import build_arm_scene
    from softquad.model.state import Control
    from softquad.physics.term import TermInputs
    from softquad.system import System
    from softquad.system.evaluation import Evaluation

    system = System(build_arm_scene(level=args.level, order=args.order).model)
    term = system.cavity_term
    if args.numpy:
        term.use_kernel = False
    walls = term.walls
    print(
        f"{args.level} order {args.order}: {len(walls.triangles)} wall triangles "
        f"of {walls.triangles.shape[1]} nodes"
    )
    x = system.rest_positions + 1e-4 * np.random.default_rng(0).standard_normal(system.rest_positions.shape)
    pressures = np.array([20e3, 10e3, 5e3, 0.0])[: len(term.cavities)]
    inputs = TermInputs(x=x, u=np.zeros(1), control=Control(pressures))
    for order in (1, 2):
        times = []
        for _ in range(args.repeats + 3):
            out = Evaluation(system.assembler, system.dofmap, order)
            t0 = time.perf_counter()
            term.evaluate(inputs, order, "exact", out)
            times.append(time.perf_counter() - t0)
        ms = np.array(times[3:]) * 1e3
        what = "gradient" if order == 1 else "with Hessian"
        print(f"  {what}: median {np.median(ms):.2f} ms, min {ms.min():.2f} ms")


if __name__ == "__main__":
    main()
