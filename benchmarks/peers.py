"""Peers side by side: one clamped block under gravity in softquad, Drake and FEniCSx (dolfinx).

    python benchmarks/peers.py                          # 15k and 27k tets, every installed peer
    python benchmarks/peers.py --case 15k --repeats 1   # one mesh, one run each
    python benchmarks/peers.py --steps 10 --case tiny   # a quick smoke run (3.3k tets)

The problem (the same for every peer): a block L x B x H = 0.2 x 0.04 x 0.04 m, built in at
x = 0 (all three displacement components of the x_min face fixed), under gravity g = 9.81 m/s^2
along -z, starting at rest from the undeformed shape; compressible Neo-Hookean with
E = 1 MPa, nu = 0.45, rho = 1080 kg/m^3 (silicone-like); dt = 10 ms, `--steps` steps (30 = 0.3 s,
about 1.5 periods of the first bending mode). One unstructured 4-node tet mesh (softquad's
`gmsh_box`) is generated once, written to `--workdir` as block_<case>.npz (points, tets,
clamped nodes, tip nodes) and block_<case>.vtk (legacy VTK 4.2, the format Drake reads), and
every peer reads those files. The tip displacement is the mean displacement of the nodes on the
free end face (x = L); the last column compares whole displacement fields at the end.

Each peer runs in its own process and its own virtual environment (the helper scripts in
benchmarks/peers/ print one JSON line); a missing peer is skipped with the reason. Threads: all
processes get OMP/OpenBLAS/MKL/numba = 1 thread (softquad would give MKL two threads from 10,000
unknowns on; one thread for every peer is the fair setting on the project's 2-core machine).

Rows (docs/peers.md explains every difference):
- softquad, NeoHookean (Bonet & Wood: mu/2 (I_C - 3) - mu ln J + lam/2 (ln J)^2), backward
  Euler converged to |g| <= 1e-7 max(|f_ext| + |M v0| / dt, |g0|) with today's Simulator API
  (`run_softquad_steps`, the one function to port to the integrator objects);
- softquad, StableNeoHookean (its fused numba kernel; the same law as Drake's);
- FEniCSx: the same law as softquad's NeoHookean, P1 on the same tets, backward Euler, SNES
  Newton with MUMPS, stopped with softquad's exact test (an SNES convergence callback);
- Drake: DeformableModel, kNeoHookean = Stable Neo-Hookean, (E, nu) chosen so that the small-
  strain mu and lam agree; its own time integrator (midpoint positions, see drake_peer.py);
- FEniCSx in "Drake mode" (not timed against softquad, a check): Drake's law, Drake's Newmark
  scheme and Drake's one-point mass matrix, to show that Drake's tip trajectory differs from the
  backward-Euler rows by its integrator, not by a different problem.

Installing the peers (each in its own venv; nothing is installed into the project's venv):
    /root/.pyenv/versions/3.11.7/bin/python3.11 -m venv /work/venvs/drake
    /work/venvs/drake/bin/pip install drake
    /root/.pyenv/versions/3.12.1/bin/python3.12 -m venv /work/venvs/fenicsx
    /work/venvs/fenicsx/bin/pip install dolfinx-solver-real      # needs Python >= 3.12
Other locations: --drake-python PATH, --fenicsx-python PATH (or SOFTQUAD_DRAKE_PYTHON,
SOFTQUAD_FENICSX_PYTHON). Timings on a shared machine are noisy: every peer is run `--repeats`
times (interleaved) and the minimum over repeats of the mean CPU time per step (the process's
own, which load inflates far less than wall time) is reported, the wall time beside it; the
first step is left out (JIT, symbolic factorisation).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
HELPERS = HERE / "peers"

SIZE_M = (0.2, 0.04, 0.04)
# gmsh target edge length (m) -> 3315, 15157 and 27572 tets (gmsh 4.15, Mesh.RandomSeed = 1).
CASES = {"tiny": 0.008, "15k": 0.0047, "27k": 0.0038}
YOUNGS_PA, POISSON, DENSITY = 1.0e6, 0.45, 1080.0
GRAVITY = (0.0, 0.0, -9.81)
DT_S = 0.01
RTOL = 1e-7  # softquad's NewtonOptions.rtol, imposed on FEniCSx as an absolute tolerance per step
PROBE_TIMES_S = (0.05, 0.1, 0.2, 0.3)
ONE_THREAD = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
    "DRAKE_NUM_THREADS": "1",
}


# ------------------------------------------------------------------------------- the mesh
def write_case(case: str, workdir: Path, steps: int, repeats: int) -> dict:
    """Generate the block mesh once, write it for every peer, and return the case description."""
    import meshio

    from softquad.materials import lame_from_youngs
    from softquad.mesh.generate import gmsh_box

    mesh = gmsh_box(SIZE_M, CASES[case])
    workdir.mkdir(parents=True, exist_ok=True)
    npz = workdir / f"block_{case}.npz"
    vtk = workdir / f"block_{case}.vtk"
    np.savez(
        npz,
        points=mesh.points,
        tets=mesh.tets,
        clamped_nodes=mesh.node_sets["x_min"],
        tip_nodes=mesh.node_sets["x_max"],
    )
    meshio.write_points_cells(str(vtk), mesh.points, [("tetra", mesh.tets)], file_format="vtk42", binary=True)
    mu, lam = lame_from_youngs(YOUNGS_PA, POISSON)
    return {
        "case": case,
        "mesh_npz": str(npz),
        "mesh_vtk": str(vtk),
        "n_tets": int(len(mesh.tets)),
        "n_nodes": int(len(mesh.points)),
        "youngs_pa": YOUNGS_PA,
        "poisson": POISSON,
        "mu": mu,
        "lam": lam,
        "density": DENSITY,
        "gravity": list(GRAVITY),
        "dt": DT_S,
        "steps": steps,
        "repeats": repeats,
        "rtol": RTOL,
        "clamp_axis": 0,
        "clamp_value": 0.0,
        "length_scale": float(np.linalg.norm(SIZE_M)),
    }


# ------------------------------------------------------------------------------- softquad
def run_softquad_steps(points, tets, clamped_nodes, law, density, gravity, dt, steps, tip_nodes):
    """softquad's part (softquad.integrators.ImplicitEuler on a System). Returns per-step wall
    times (s), Newton iterations per step, the mean displacement (m) of the tip nodes after
    each step, the final displacement field (n, 3) and the static tip displacement (m) for
    reference (not timed)."""
    from softquad.integrators import ImplicitEuler, Static
    from softquad.mesh.tetmesh import TetMesh
    from softquad.model.model import Body, Fixed, MaterialAssignment, Model
    from softquad.model.state import Control
    from softquad.system import System

    mesh = TetMesh(points=points, tets=tets)
    model = Model(
        bodies=(Body("block", mesh, (MaterialAssignment(law, density),)),),
        fixed=(Fixed("block", clamped_nodes),),
        gravity=np.asarray(gravity, dtype=float),
    )
    system = System(model)
    integrator = ImplicitEuler()  # default NewtonOptions: |g| <= 1e-7 (|f_ext| + |M v0| / dt)
    state = system.rest_state()
    step_s, cpu_s, iterations, tip = [], [], [], []
    for _ in range(steps):
        t, c = time.perf_counter(), time.process_time()
        state, st = integrator.step(system, state, Control(), dt)
        st.raise_for_status()
        step_s.append(time.perf_counter() - t)
        cpu_s.append(time.process_time() - c)
        iterations.append(st.iterations)
        u_tip = (state.positions[tip_nodes] - points[tip_nodes]).mean(axis=0)
        tip.append([state.time, *u_tip.tolist()])
    final_u = state.positions - points
    static, report = Static().step(system, system.rest_state(), Control(), 0.0)
    report.raise_for_status()
    return {
        "step_s": step_s,
        "cpu_s": cpu_s,
        "iterations": iterations,
        "tip": tip,
        "final_u": final_u.tolist(),
        "static_tip": (static.positions[tip_nodes] - points[tip_nodes]).mean(axis=0).tolist(),
    }


def softquad_peer(case: dict, law_name: str) -> dict:
    """Runs in a child process (`peers.py --softquad CASE.json LAW`), like the other peers."""
    import softquad
    from softquad.materials import NeoHookean, StableNeoHookean

    laws = {"neo_hookean": NeoHookean, "stable_neo_hookean": StableNeoHookean}
    law = laws[law_name](case["mu"], case["lam"])
    m = np.load(case["mesh_npz"])
    runs = [
        run_softquad_steps(
            m["points"],
            m["tets"],
            m["clamped_nodes"],
            law,
            case["density"],
            case["gravity"],
            case["dt"],
            case["steps"],
            m["tip_nodes"],
        )
        for _ in range(case["repeats"])
    ]
    return {
        "peer": "softquad",
        "version": getattr(softquad, "__version__", "?"),
        "law": law_name,
        "n_nodes": int(len(m["points"])),
        "n_tets": int(len(m["tets"])),
        "step_s": [r["step_s"] for r in runs],
        "cpu_s": [r["cpu_s"] for r in runs],
        "iterations": runs[0]["iterations"],
        "tip": runs[0]["tip"],
        "final_u": runs[0]["final_u"],
        "static_tip": runs[0]["static_tip"],
    }


# ------------------------------------------------------------------------------- the peers
def peer_commands(args, case_json: Path) -> list[dict]:
    """Every row: its name, the interpreter, the command, and whether it is timed."""
    me = [sys.executable, str(Path(__file__).resolve()), "--softquad", str(case_json)]
    drake_py = args.drake_python or os.environ.get("SOFTQUAD_DRAKE_PYTHON", "/work/venvs/drake/bin/python")
    fenicsx_py = args.fenicsx_python or os.environ.get(
        "SOFTQUAD_FENICSX_PYTHON", "/work/venvs/fenicsx/bin/python"
    )
    fx = [fenicsx_py, str(HELPERS / "fenicsx_peer.py"), str(case_json)]
    rows = [
        {
            "name": "softquad",
            "detail": "NeoHookean, backward Euler",
            "cmd": [*me, "neo_hookean"],
            "python": sys.executable,
            "timed": True,
            "reference": True,
        },
        {
            "name": "softquad SNH",
            "detail": "StableNeoHookean (fused numba kernel), backward Euler",
            "cmd": [*me, "stable_neo_hookean"],
            "python": sys.executable,
            "timed": True,
        },
        {
            "name": "FEniCSx",
            "detail": "same NeoHookean, P1, backward Euler, SNES + MUMPS Cholesky",
            "cmd": fx,
            "python": fenicsx_py,
            "timed": True,
            "install": "python3.12 -m venv /work/venvs/fenicsx && /work/venvs/fenicsx/bin/pip install "
            "dolfinx-solver-real",
        },
        {
            "name": "Drake",
            "detail": "DeformableModel kNeoHookean (Stable NH), Newmark g=1 b=1/2",
            "cmd": [drake_py, str(HELPERS / "drake_peer.py"), str(case_json)],
            "python": drake_py,
            "timed": True,
            "install": "python3.11 -m venv /work/venvs/drake && /work/venvs/drake/bin/pip install drake",
        },
        {
            "name": "FEniCSx as Drake",
            "detail": "Drake's law, scheme and one-point mass, softquad's stop (a check)",
            "cmd": [*fx, "--law", "drake_snh", "--scheme", "drake_newmark", "--mass", "one_point"],
            "python": fenicsx_py,
            "timed": False,
            "once": True,
            "compare_to": "Drake",
        },
        {
            "name": "FEniCSx as Drake, Drake's stop",
            "detail": "the same, stopped at norm(r) < max(1e-2 norm(r0), 1e-6 N) as Drake's FemSolver",
            "cmd": [
                *fx,
                "--law",
                "drake_snh",
                "--scheme",
                "drake_newmark",
                "--mass",
                "one_point",
                "--drake-rtol",
                "1e-2",
            ],
            "python": fenicsx_py,
            "timed": False,
            "once": True,
            "compare_to": "Drake",
        },
    ]
    return [r for r in rows if not args.peers or r["name"] in args.peers]


def run_peer(row: dict) -> dict:
    if not Path(row["python"]).exists():
        return {"skipped": f"{row['python']} not found; install: {row.get('install', '?')}"}
    env = {**os.environ, **ONE_THREAD}
    out = subprocess.run(row["cmd"], capture_output=True, text=True, env=env)
    lines = out.stdout.strip().splitlines()
    if out.returncode != 0 or not lines:
        tail = (out.stderr or out.stdout).strip().splitlines()[-3:]
        return {"skipped": f"failed (exit {out.returncode}): " + " | ".join(tail)}
    return json.loads(lines[-1])


def ms_per_step(result: dict, key: str = "cpu_s") -> float:
    """Minimum over repeats of the mean step time (key "cpu_s": the process's CPU time, which a
    loaded machine inflates far less than "step_s", the wall time), first (warm-up) step left out."""
    return 1e3 * min(float(np.mean(s[1:])) for s in result[key])


def tip_at(result: dict, t: float) -> np.ndarray:
    rows = np.array(result["tip"])
    k = int(np.argmin(np.abs(rows[:, 0] - t)))
    if abs(rows[k, 0] - t) > 1e-9:
        return np.full(3, np.nan)
    return rows[k, 1:]


def report(case: dict, rows: list[dict], results: dict[str, dict]) -> list[str]:
    ref = results.get("softquad", {})
    ref_ms = ms_per_step(ref) if "step_s" in ref else float("nan")
    probes = [t for t in PROBE_TIMES_S if t <= case["steps"] * case["dt"] + 1e-12]
    head = (
        "| peer | what it solves | CPU ms/step | x softquad | wall ms/step | Newton it/step | CPU ms/it | "
        + " | ".join(f"tip dz at {t:g} s (mm)" for t in probes)
        + " | end: max node diff vs softquad (mm) |"
    )
    lines = [
        f"### {case['case']}: {case['n_tets']} tets, {case['n_nodes']} nodes, dt = {case['dt']} s, "
        f"{case['steps']} steps",
        "",
        head,
        "|" + "---|" * (head.count("|") - 1),
    ]
    for row in rows:
        r = results[row["name"]]
        if "skipped" in r:
            lines.append(f"| {row['name']} | skipped: {r['skipped']} |")
            continue
        ms = ms_per_step(r)
        its = r.get("iterations")
        it_txt = f"{np.mean(its):.1f}" if its else "n/a"
        per_it = f"{ms / np.mean(its):.0f}" if its and row["timed"] else ""
        wall = ms_per_step(r, "step_s")
        timing = (f"{ms:.0f}", f"{ms / ref_ms:.2f}", f"{wall:.0f}") if row["timed"] else ("(check)", "", "")
        dz = " | ".join(f"{1e3 * tip_at(r, t)[2]:.3f}" for t in probes)
        diff = "n/a"
        if "final_u" in r and "final_u" in ref:
            diff = f"{1e3 * np.abs(np.array(r['final_u']) - np.array(ref['final_u'])).max():.3g}"
        cells = [row["name"], row["detail"], *timing, it_txt, per_it, dz, diff]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    if "final_u" in ref:
        u_max = 1e3 * np.linalg.norm(np.array(ref["final_u"]), axis=1).max()
        lines.append(f"Largest nodal displacement at the end (softquad): {u_max:.3f} mm.")
    for row in rows:
        other = results.get(row.get("compare_to", ""), {})
        mine = results[row["name"]]
        if "final_u" in other and "final_u" in mine:
            d = 1e3 * np.abs(np.array(mine["final_u"]) - np.array(other["final_u"])).max()
            its = mine.get("iterations")
            lines.append(
                f"{row['name']} vs {row['compare_to']}: max node difference at the end {d:.3g} mm"
                + (f" ({np.mean(its):.2f} Newton it/step)." if its else ".")
            )
    if "static_tip" in ref:
        lines.append(f"Static sag of the tip (softquad, NeoHookean): {1e3 * ref['static_tip'][2]:.3f} mm.")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--case", choices=[*CASES, "all"], default="all", help="all = 15k and 27k")
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--repeats", type=int, default=3, help="runs per peer, interleaved")
    ap.add_argument("--workdir", type=Path, default=Path("runs/peers"))
    ap.add_argument("--peers", nargs="*", default=None, help="subset of row names")
    ap.add_argument("--drake-python", default=None)
    ap.add_argument("--fenicsx-python", default=None)
    args = ap.parse_args()
    cases = ["15k", "27k"] if args.case == "all" else [args.case]
    print(
        f"# {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"{time.strftime('%Y-%m-%d %H:%M')}; load average {os.getloadavg()[0]:.1f} at start"
    )
    for name in cases:
        case = write_case(name, args.workdir, args.steps, 1)
        case_json = args.workdir / f"case_{name}.json"
        case_json.write_text(json.dumps(case, indent=1))
        rows = peer_commands(args, case_json)
        results: dict[str, dict] = {}
        # Repeats are interleaved (each peer once, then again) so that every peer sees the same
        # mix of load on a shared machine; each run is a fresh process.
        for rep in range(args.repeats):
            for row in rows:
                if row.get("once") and rep > 0 or "skipped" in results.get(row["name"], {}):
                    continue
                r = run_peer(row)
                print(
                    f"  {name} run {rep + 1} (load {os.getloadavg()[0]:.1f}): {row['name']}: "
                    + (
                        r["skipped"]
                        if "skipped" in r
                        else f"{ms_per_step(r):.0f} CPU ms/step, {ms_per_step(r, 'step_s'):.0f} wall"
                    ),
                    flush=True,
                )
                if row["name"] in results and "step_s" in r:
                    results[row["name"]]["step_s"] += r["step_s"]
                    results[row["name"]]["cpu_s"] += r["cpu_s"]
                else:
                    results[row["name"]] = r
        (args.workdir / f"results_{name}.json").write_text(json.dumps(results))
        print("\n".join(["", *report(case, rows, results), ""]), flush=True)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--softquad":
        with open(sys.argv[2]) as f:
            print(json.dumps(softquad_peer(json.load(f), sys.argv[3])))
    else:
        main()
