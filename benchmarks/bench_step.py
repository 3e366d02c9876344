"""Benchmark: one converged implicit Euler step of the PMSQ arm (gravity + cavity pressure).

    python benchmarks/bench_step.py                 # coarse and paper arm, PARDISO and SciPy
    python benchmarks/bench_step.py --case paper --solver scipy
    python benchmarks/bench_step.py --case paper --policy direct   # one factorisation per iteration
    python benchmarks/bench_step.py --case coarse --order 2 --policy default
    python benchmarks/bench_step.py --case paper --policy hold --predictor acceleration  # factor held
    python benchmarks/bench_step.py --case paper --profile        # per-phase times (step_phases.py)
    python benchmarks/bench_step.py --case paper --history        # Newton residuals / tolerance
    python benchmarks/bench_step.py --case coarse --policy hold --set contraction=0.7

Each case runs in its own process (clean peak memory). The scenario is the periodic
experiment's: the arm in equilibrium under gravity with 20 kPa in cavities 2 and 4, then steps of
dt = 0.01 s while that pressure rises by 1 kPa per step (a quasi-static load change, as in
the paper's experiments). Reported: ms per step, Newton iterations per step, the split into
assembly / factorisation / solve, the process CPU time per step (the machine is shared: CPU
time is less inflated by other load than wall time), the factorisations per step and the
chord and PCG iterations of the Newton factor policy (--policy, see POLICIES and
softquad.solvers.newton), and the peak resident memory of the process.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import resource
import subprocess
import sys
import time
from typing import Any

from softquad.solvers.newton import HOLD_ACROSS_STEPS, NewtonOptions

CASES = {"coarse": "coarse", "paper": "paper"}
#: Newton factor policies (NewtonOptions fields); "default" is NewtonOptions() as it stands.
POLICIES = {
    "default": {},
    "direct": {"reuse_factor": False, "krylov": False},  # a factorisation every iteration
    "chord": {"reuse_factor": True, "krylov": False},
    "krylov": {"reuse_factor": False, "krylov": True},
    "across": {"reuse_across_solves": True},  # the held factor also lives from step to step
    "across-chord": {"reuse_across_solves": True, "krylov": False},  # refactor when chord fails
    "secant": {"secant_pairs": 8},  # chord steps corrected by L-BFGS pairs (solvers.quasi_newton)
    "across-secant": {"reuse_across_solves": True, "secant_pairs": 8},
    "across-secant-chord": {"reuse_across_solves": True, "secant_pairs": 8, "krylov": False},
    "per-step": {"factor_precision": "single"},  # what `softquad run --no-hold-factor` uses
    "hold": HOLD_ACROSS_STEPS,  # the tuned one (solvers.newton); use with --predictor acceleration
    # HOLD_ACROSS_STEPS as session 7 left it: float64 factor, not rotated, contraction 0.5
    "hold7": {"reuse_across_solves": True, "secant_pairs": 8, "krylov": False, "contraction": 0.5},
}


def run_case(
    level: str,
    solver: str,
    steps: int,
    policy: str = "default",
    order: int = 1,
    save: str | None = None,
    profile: bool = False,
    predictor: str = "velocity",
    overrides: dict | None = None,
    history: bool = False,
) -> dict:
    import numpy as np

    from softquad.experiments.arm_plant import build_arm_plant
    from softquad.experiments.config import ExperimentConfig
    from softquad.model.state import Control

    t0 = time.perf_counter()
    histories: list = []
    if history:  # every Newton solve's |g| per iteration, over its tolerance
        import softquad.integrators.base as integrators_base

        minimize = integrators_base.minimize

        def recording(*args, **kwargs):
            result = minimize(*args, **kwargs)
            histories.append([float(h / result.tolerance) for h in result.history])
            return result

        integrators_base.minimize = recording  # type: ignore[assignment]
    plant = build_arm_plant(ExperimentConfig(level=level, linear_solver=solver, order=order))
    setup = time.perf_counter() - t0
    integrator: Any = plant.integrator
    # The policy over NewtonOptions' defaults (not over the plant's own, which holds the
    # factor since session 8): "default" is NewtonOptions() as it stands.
    integrator.newton = NewtonOptions(**{**POLICIES[policy], **(overrides or {})})
    integrator.predictor = predictor
    p = np.array([0.0, 20e3, 0.0, 20e3])
    plant.reset(plant.equilibrium(p, load_steps=2))
    # Warm-up step (numba compilation, PARDISO analysis), not timed.
    plant.step(Control(p + [0, 1e3, 0, 1e3]), 0.01)
    rows = []
    phases = None
    if profile:
        import cProfile
        import pstats

        from step_phases import PhaseTimer

        phases = PhaseTimer(plant).__enter__()
        prof = cProfile.Profile()
        prof.enable()
    t_loop = time.perf_counter()
    for k in range(steps):
        pk = p + (k + 2) * np.array([0, 1e3, 0, 1e3])
        t, cpu = time.perf_counter(), time.process_time()
        plant.step(Control(pk), 0.01)
        st = plant.last_report
        assert st is not None
        rows.append(
            (
                time.perf_counter() - t,
                st.iterations,
                st.assembly_s,
                st.factor_s,
                st.solve_s,
                time.process_time() - cpu,
                st.factorizations,
                st.reused,
                st.krylov_iterations,
            )
        )
    loop_s = time.perf_counter() - t_loop
    a = np.array(rows)
    extra: dict = {}
    if phases is not None:
        prof.disable()
        phases.__exit__(None, None, None)
        extra["phases"] = phases.table(steps, loop_s)
        pstats.Stats(prof, stream=sys.stderr).sort_stats("tottime").print_stats(25)
    c = plant.scene.meshes.counts
    if save:
        np.save(save, plant.state.positions)

    return {
        "level": level,
        "solver": integrator.solver(plant.system).name,
        "tets": c["actuator_tets"] + c["spine_tets"],
        "unknowns": plant.system.dofmap.n_reduced,
        "nnz": plant.system.assembler.nnz,
        "setup_s": setup,
        "ms_per_step": 1e3 * a[:, 0].mean(),
        "newton_iterations_per_step": a[:, 1].mean(),
        "ms_per_iteration": 1e3 * a[:, 0].sum() / a[:, 1].sum(),
        "assembly_ms_per_step": 1e3 * a[:, 2].mean(),
        "factor_ms_per_step": 1e3 * a[:, 3].mean(),
        "solve_ms_per_step": 1e3 * a[:, 4].mean(),
        "cpu_ms_per_step": 1e3 * a[:, 5].mean(),
        "cpu_ms_per_step_min": 1e3 * a[:, 5].min(),
        "factorizations_per_step": a[:, 6].mean(),
        "chord_iterations_per_step": a[:, 7].mean(),
        "pcg_iterations_per_step": a[:, 8].mean(),
        "policy": policy,
        "predictor": predictor,
        "overrides": overrides or {},
        "order": order,
        "load_average": os.getloadavg()[0],
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "steps": steps,
        "max_displacement_m": float(np.abs(plant.state.positions - plant.system.rest_positions).max()),
        "final_positions_sha256": hashlib.sha256(plant.state.positions.tobytes()).hexdigest()[:16],
        **extra,
        **({"residual_over_tolerance_per_timed_step": histories[-steps:]} if history else {}),
    }


def parse_overrides(items: list[str]) -> dict:
    """["contraction=0.5", "krylov=false"] -> {"contraction": 0.5, "krylov": False}."""
    out: dict = {}
    for item in items:
        key, _, value = item.partition("=")
        low = value.lower()
        out[key] = low == "true" if low in ("true", "false") else json.loads(value)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", choices=list(CASES), default=None)
    ap.add_argument("--solver", default=None, help="pardiso | scipy")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--policy", choices=list(POLICIES), default="default", help="Newton factor policy")
    ap.add_argument(
        "--predictor",
        choices=("velocity", "acceleration", "previous"),
        default="velocity",
        help="first Newton iterate (ImplicitEuler predictor)",
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="override a NewtonOptions field of the policy (e.g. --set contraction=0.5)",
    )
    ap.add_argument("--order", type=int, choices=(1, 2), default=1, help="tet4 (1) or tet10 (2)")
    ap.add_argument("--save", default=None, help="with --case: write the final positions (.npy)")
    ap.add_argument(
        "--profile",
        action="store_true",
        help="with --case: per-phase times (step_phases.py) in the JSON and cProfile's top 25 on stderr",
    )
    ap.add_argument(
        "--history",
        action="store_true",
        help="with --case: each timed step's Newton residuals |g| / tolerance in the JSON",
    )
    args = ap.parse_args()
    if args.case:
        r = run_case(
            CASES[args.case],
            args.solver,
            args.steps,
            args.policy,
            args.order,
            args.save,
            args.profile,
            args.predictor,
            parse_overrides(args.set),
            args.history,
        )
        print(json.dumps(r))
        return
    print(
        f"# {platform.machine()} {platform.processor()}, Python {platform.python_version()}, "
        f"{time.strftime('%Y-%m-%d')}"
    )
    print(
        "| arm mesh | tets | unknowns | solver | ms/step | Newton it/step | ms/iteration | "
        "assembly ms | factor ms | solve ms | peak RSS MB | CPU ms/step | factorisations/step |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for case in CASES:
        for solver in ("pardiso", "scipy"):
            cmd = [sys.executable, __file__, "--case", case, "--solver", solver, "--steps", str(args.steps)]
            out = subprocess.run(
                [*cmd, "--policy", args.policy, "--order", str(args.order)],
                capture_output=True,
                text=True,
                check=True,
            )
            r = json.loads(out.stdout.strip().splitlines()[-1])
            print(
                f"| {r['level']} | {r['tets']} | {r['unknowns']} | {r['solver']} | "
                f"{r['ms_per_step']:.0f} | {r['newton_iterations_per_step']:.1f} | "
                f"{r['ms_per_iteration']:.0f} | {r['assembly_ms_per_step']:.0f} | "
                f"{r['factor_ms_per_step']:.0f} | {r['solve_ms_per_step']:.0f} | "
                f"{r['peak_rss_mb']:.0f} | {r['cpu_ms_per_step']:.0f} | {r['factorizations_per_step']:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
