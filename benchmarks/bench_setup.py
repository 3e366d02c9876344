"""The cost of building a System (DOF map, tie condensation, the CSR pattern and the
element-to-CSR maps) for an arm mesh: set-up paid by every plant, reproduce stage and test.

    python benchmarks/bench_setup.py --level coarse --order 2 [--repeats 2]

Prints the process CPU seconds of each build and the pattern's nnz. With --unique, also times
np.unique against fem.csr_map.sorted_unique on 5.4 M random int64 keys with duplicates (the
size of a coarse tet10 block's pair keys), the reason the assembler uses the latter.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from softquad.arm.scene import build_arm_scene
from softquad.fem.csr_map import sorted_unique
from softquad.system.system import System


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--level", default="coarse")
    ap.add_argument("--order", type=int, default=1, choices=(1, 2))
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--unique", action="store_true", help="also time np.unique against sorted_unique")
    args = ap.parse_args()
    if args.unique:
        rng = np.random.default_rng(0)
        x = rng.integers(0, 21867**2, size=3_400_000).astype(np.int64)
        x = np.concatenate([x, x[:2_000_000]])
        t = time.perf_counter()
        a = np.unique(x)
        t_np = time.perf_counter() - t
        t = time.perf_counter()
        b = sorted_unique(x)
        t_sorted = time.perf_counter() - t
        print(f"np.unique {t_np:.3f} s, sorted_unique {t_sorted:.3f} s, equal: {np.array_equal(a, b)}")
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
