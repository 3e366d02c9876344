"""Benchmark: one PARDISO SPD factorisation and solve of the arm's Newton matrix, by MKL branch
and thread count.

    python benchmarks/bench_factor.py --level paper                  # softquad's defaults
    python benchmarks/bench_factor.py --level paper --cbwr COMPATIBLE --threads 1
    python benchmarks/bench_factor.py --level coarse --order 2 --threads 2
    python benchmarks/bench_factor.py --level paper --iparm 24=0    # without the two-level mode
    python benchmarks/bench_factor.py --level paper --iparm 2=0     # minimum-degree ordering

Each run is its own process (MKL's CNR branch and thread count are fixed once per process).
The matrix is the arm's elastic tangent at rest plus diag(M) / h^2 (h = 10 ms), in the reduced pattern
a Newton step factors. Prints the factor's non-zeros and Mflop (PARDISO's own counts), the
first call (analysis + factorisation) and the minimum of 5 refactorisations and of 5 solves,
and a hash of one solution, so that branches and thread counts can be compared bit for bit.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time


def run(level: str, order: int, iparm: dict[int, int]) -> dict:
    import numpy as np

    from softquad.arm.scene import build_arm_scene
    from softquad.system.system import System

    s = System(build_arm_scene(level=level, order=order).model)
    a = s.assembler
    data = s.evaluate_at(s.rest_positions, 2).H.copy()
    rows = np.repeat(np.arange(a.n), np.diff(a.indptr))
    data[rows == a.indices] += s.mass_reduced.diagonal() / 0.01**2  # a diagonal (lumped) share of M / h^2
    solver = s.linear_solver("pardiso")
    for k, v in iparm.items():  # 1-based, as in the MKL manual; before the analysis
        solver._iparm[k - 1] = v
    t0 = time.perf_counter()
    solver.factor(data)
    first = time.perf_counter() - t0
    factor, solve = [], []
    b = np.random.default_rng(0).standard_normal(a.n)
    for _ in range(5):
        t0 = time.perf_counter()
        solver.factor(data)
        factor.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        x = solver.solve(b)
        solve.append(time.perf_counter() - t0)
    import threadpoolctl

    mkl = [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["internal_api"] == "mkl"]
    return {
        "level": level,
        "order": order,
        "unknowns": a.n,
        "nnz": a.nnz,
        "factor_nnz": solver.factor_nnz,
        "factor_mflop": solver.factor_mflop,
        "cbwr": solver.reproducibility["requested"],
        "iparm": {str(k): v for k, v in iparm.items()},
        "mkl_threads": mkl,
        "first_ms": 1e3 * first,
        "factor_ms_min": 1e3 * min(factor),
        "solve_ms_min": 1e3 * min(solve),
        "solution_sha256": hashlib.sha256(x.tobytes()).hexdigest()[:16],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--level", default="paper")
    ap.add_argument("--order", type=int, default=1)
    ap.add_argument("--cbwr", help="MKL CNR branch (SOFTQUAD_MKL_CBWR); default: softquad's")
    ap.add_argument("--threads", type=int, help="MKL threads (MKL_NUM_THREADS); default: softquad's")
    ap.add_argument(
        "--iparm", action="append", default=[], metavar="K=V", help="set PARDISO iparm(K) (1-based) to V"
    )
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    iparm = {int(k): int(v) for k, v in (item.split("=") for item in args.iparm)}
    if args.child:
        print(json.dumps(run(args.level, args.order, iparm)))
        return
    env = dict(os.environ)
    if args.cbwr:
        env["SOFTQUAD_MKL_CBWR"] = args.cbwr
    if args.threads:
        env["MKL_NUM_THREADS"] = str(args.threads)
    cmd = [sys.executable, __file__, "--child", "--level", args.level, "--order", str(args.order)]
    cmd += [f"--iparm={item}" for item in args.iparm]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    print(out.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    main()
