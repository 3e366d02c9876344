"""The cost of building a System (DOF map, tie condensation, the CSR pattern and the
element-to-CSR maps) for an arm mesh: set-up paid by every plant, reproduce stage and test.

    python benchmarks/bench_setup.py --level coarse --order 2 [--repeats 2]

Prints the process CPU seconds of each build and the pattern's nnz.
"""

from __future__ import annotations

import argparse
import time

from softquad.arm.scene import build_arm_scene
from softquad.system.system import System


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--level", default="coarse")
    ap.add_argument("--order", type=int, default=1, choices=(1, 2))
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    scene = build_arm_scene(level=args.level, order=args.order)  # the mesh (cached), not timed
    times = []
    for _ in range(args.repeats):
        t = time.process_time()
        system = System(scene.model)
        times.append(time.process_time() - t)
    nnz = system.assembler.nnz
    print(f"{args.level} order {args.order}: System build CPU s {[round(x, 2) for x in times]}, nnz {nnz}")


if __name__ == "__main__":
    main()
