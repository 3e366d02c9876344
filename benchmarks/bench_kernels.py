"""Benchmark: the parts of one Newton iteration of the PMSQ arm, phase by phase (ms).

    python benchmarks/bench_kernels.py                       # coarse tet4, coarse tet10, paper tet4
    python benchmarks/bench_kernels.py --case paper4 --repeats 9
    python benchmarks/bench_kernels.py --case coarse4 --cbwr OFF  # MKL reproducibility mode

Each case runs in its own process (MKL's reproducibility mode is fixed per process). The arm
is bent analytically (a 0.5 rad circular bend in the horizontal plane with a vertical
stretch), so the element kernels see rotated, stretched and partly indefinite points; no
Newton solve is needed. Phases:
  kernel   per-element energies, gradients and Hessians into arrays (element_values)
  fused    the same, condensed straight into the reduced CSR values / gradient (assemble_block)
  walls    the cavity-wall block's element matrices added through the map (add_element_matrices)
  refill   all blocks' fused order-2 assembly + walls: the Hessian refill of one iteration
  factor   PARDISO numeric Cholesky (analysis reused), 1 and 2 MKL threads; solve: one solve
Times are minima over repeats of wall time (and of the thread's CPU time, which excludes
waiting for a CPU on a shared machine). PROVISIONAL on a shared, loaded 2-core VM.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import time

CASES = {
    "coarse4": ("coarse", 1, False),
    "coarse10": ("coarse", 2, False),
    "paper4": ("paper", 1, False),
    # the same arms meshed as one conforming body (no tie): the pattern a tie must compete with
    "coarse4-conforming": ("coarse", 1, True),
    "paper4-conforming": ("paper", 1, True),
}
DEFAULT_CASES = ("coarse4", "coarse10", "paper4")


def bent(X):
    """0.5 rad circular bend of the arm (along x) toward +y, plus a 5 % vertical stretch."""
    import numpy as np

    theta = 0.5
    x0 = X[:, 0].min()
    R = (X[:, 0].max() - x0) / theta
    phi = (X[:, 0] - x0) / R
    r = R - X[:, 1]
    return np.column_stack(
        [x0 + r * np.sin(phi), R - r * np.cos(phi), X[:, 2] * (1 + 0.05 * np.sin(np.pi * phi / theta))]
    )


def timed(f, repeats):
    """(min wall ms, min thread-CPU ms) over repeats, after one untimed call (compilation)."""
    f()
    wall = cpu = float("inf")
    for _ in range(repeats):
        t, c = time.perf_counter(), time.thread_time()
        f()
        cpu = min(cpu, time.thread_time() - c)
        wall = min(wall, time.perf_counter() - t)
    return 1e3 * wall, 1e3 * cpu


def pattern_counts(system) -> dict:
    """The tie's share of the pattern: zero weights in T, and the nnz the pattern would have
    with them kept (structurally T^T K T with explicit zeros counted)."""
    import numpy as np
    import scipy.sparse as sp

    from softquad.fem.kinematics import element_dofs

    T = system.dofmap.T
    n_full = T.shape[0]
    rows, cols = [], []
    for b in system.elastic_terms:
        d = element_dofs(b.kinematics.nodes)
        rows.append(np.repeat(d, d.shape[1], axis=1).ravel())
        cols.append(np.tile(d, (1, d.shape[1])).ravel())
    r, c = np.concatenate(rows), np.concatenate(cols)
    K = sp.csr_matrix((np.ones(len(r)), (r, c)), shape=(n_full, n_full))
    Ts = T.copy()
    Ts.data = np.ones_like(Ts.data)  # every stored entry, zero weights included
    Tn = T.copy()
    Tn.eliminate_zeros()
    Tn.data = np.ones_like(Tn.data)
    return {
        "tie_zero_weights": int(np.sum(T.data == 0.0)),
        "tie_slave_dofs": int(np.sum(np.diff(T.indptr) > 1)),
        "nnz_elastic_structural": int((Tn.T @ K @ Tn).nnz),
        "nnz_elastic_with_zero_weights": int((Ts.T @ K @ Ts).nnz),
    }


def run_case(case: str, repeats: int) -> dict:
    import numpy as np
    from threadpoolctl import threadpool_limits

    from softquad.arm.scene import build_arm_scene
    from softquad.fem.elastic import element_values
    from softquad.solvers.linear import PardisoSPD
    from softquad.system.system import System

    level, order, conforming = CASES[case]
    scene = build_arm_scene(level=level, order=order, conforming=conforming)
    t = time.perf_counter()
    system = System(scene.model)  # read-only use: blocks, DOF map, assembler
    setup_s = time.perf_counter() - t
    A = system.assembler
    x = bent(system.rest_positions)
    out: dict = {"case": case, "unknowns": A.n, "nnz": A.nnz, "system_setup_s": setup_s, "phases": {}}
    out.update(pattern_counts(system))
    ph = out["phases"]
    g, H = np.zeros(A.n), np.zeros(A.nnz)
    for b in system.elastic_terms:
        tag = f"{b.name.split(':')[0]} ({type(b.law).__name__}, {b.kinematics.n_elements} el)"
        for project in (False, True):
            p = "proj" if project else "exact"
            ph[f"kernel {p} {tag}"] = timed(
                lambda b=b, p=project: element_values(b.law, x, b.kinematics, 2, p), repeats
            )
            ph[f"fused {p} {tag}"] = timed(
                lambda b=b, p=project: A.assemble_block(b.name, b.law, x, b.kinematics, 2, p, g, H), repeats
            )
        ph[f"kernel order1 {tag}"] = timed(lambda b=b: element_values(b.law, x, b.kinematics, 1), repeats)
        ph[f"fused order1 {tag}"] = timed(
            lambda b=b: A.assemble_block(b.name, b.law, x, b.kinematics, 1, False, g), repeats
        )
        ph[f"fused order0 {tag}"] = timed(
            lambda b=b: A.assemble_block(b.name, b.law, x, b.kinematics, 0, False), repeats
        )
    walls = [k for k in A.maps if k.startswith("cavity")]
    Kw = {
        k: np.ones((A.maps[k].n_elements, A.maps[k].dofs_per_element, A.maps[k].dofs_per_element))
        for k in walls
    }
    ph["walls scatter"] = timed(lambda: [A.add_element_matrices(k, Kw[k], H) for k in walls], repeats)

    def refill(project):
        H[:] = 0.0
        g[:] = 0.0
        for b in system.elastic_terms:
            A.assemble_block(b.name, b.law, x, b.kinematics, 2, project, g, H)
        for k in walls:
            A.add_element_matrices(k, Kw[k], H)

    for project in (False, True):
        ph[f"refill {'proj' if project else 'exact'} (all blocks + walls)"] = timed(
            lambda p=project: refill(p), repeats
        )
    refill(True)  # the projected elastic Hessian is SPD with the clamped base: factor that
    solver = PardisoSPD(A.indptr, A.indices, A.upper, A.n)
    t = time.perf_counter()
    solver.factor(H)
    out["pardiso_first_factor_s"] = time.perf_counter() - t
    out["pardiso_reproducibility"] = solver.reproducibility
    out["factor_nnz"] = solver.factor_nnz
    out["factor_mflop"] = solver.factor_mflop
    for threads in (1, 2):
        with threadpool_limits(limits={"mkl": threads}):
            ph[f"factor mkl{threads}"] = timed(lambda: solver.factor(H), repeats)
            ph[f"solve mkl{threads}"] = timed(lambda: solver.solve(g), repeats)
    dx = solver.solve(g)
    out["solve_residual"] = float(np.linalg.norm(A.csr(H) @ dx - g) / np.linalg.norm(g))
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", choices=list(CASES), default=None)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--all", action="store_true", help="also the conforming (untied) arms")
    ap.add_argument("--cbwr", default=None, help="MKL CNR branch for this run: OFF, AUTO, COMPATIBLE, AVX2")
    args = ap.parse_args()
    if args.case:
        if args.cbwr:
            from softquad.solvers.linear import configure_mkl_reproducibility

            configure_mkl_reproducibility(args.cbwr)
        print(json.dumps(run_case(args.case, args.repeats)))
        return
    stamp = f"{platform.machine()}, Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}"
    print(f"# {stamp}; PROVISIONAL (shared machine)")
    for case in CASES if args.all else DEFAULT_CASES:
        cmd = [sys.executable, __file__, "--case", case, "--repeats", str(args.repeats)]
        if args.cbwr:
            cmd += ["--cbwr", args.cbwr]
        r = json.loads(
            subprocess.run(cmd, capture_output=True, text=True, check=True).stdout.strip().splitlines()[-1]
        )
        print(
            f"\n## {case}: {r['unknowns']} unknowns, nnz {r['nnz']}, factor nnz {r['factor_nnz']}, "
            f"{r['factor_mflop']} Mflop, set-up {r['system_setup_s']:.1f} s, "
            f"peak RSS {r['peak_rss_mb']:.0f} MB, MKL CNR {r['pardiso_reproducibility']['requested']}; "
            f"tie: {r['tie_zero_weights']} zero weights, elastic pattern {r['nnz_elastic_structural']} "
            f"(with zero weights kept {r['nnz_elastic_with_zero_weights']})"
        )
        print("| phase | wall ms (min) | thread CPU ms (min) |\n|---|---|---|")
        for k, (w, c) in r["phases"].items():
            print(f"| {k} | {w:.2f} | {c:.2f} |")


if __name__ == "__main__":
    main()
