"""Cost and arm-rate error of flight with reduced-order arms (softquad fly --arms rom).

    python benchmarks/bench_flight_rom.py [--scenario hover-morphing] [--level tiny]
        [--duration 2] [--rates 500 250 100 50] [--out runs/bench_flight_rom]

For each arm rate it flies the scenario (run_scenario, control at the vehicle's 500 Hz, no
plots, no PVD) and reports, per simulated second, the flight loop's wall time and this
process's CPU time over the loop (summary.json's cpu_s_per_simulated_s, time.process_time:
all threads of this process), plus the setup (ROM load, hover trim). The first rate is the
reference: for every other rate the largest difference over the run of the hub position
(m), attitude (deg) and tip displacement (m) against it, from the trajectory CSVs (same
control steps). The load average is printed: on a shared machine the wall times are
provisional. Results also go to OUT/results.json.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np


def read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path) as fh:
        cols = fh.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return {c: data[:, i] for i, c in enumerate(cols)}


def attitude_difference_deg(a: dict, b: dict) -> np.ndarray:
    qa = np.stack([a[k] for k in ("qw", "qx", "qy", "qz")], axis=1)
    qb = np.stack([b[k] for k in ("qw", "qx", "qy", "qz")], axis=1)
    dot = np.clip(np.abs(np.sum(qa * qb, axis=1)), 0.0, 1.0)
    return np.degrees(2.0 * np.arccos(dot))


def static_check(level: str, rom: str | None) -> dict:
    import dataclasses

    from softquad.arm.scene import build_arm_scene
    from softquad.integrators import Static
    from softquad.model.state import Control
    from softquad.physics.follower import FollowerForceTerm
    from softquad.quad.arms import HubMotion
    from softquad.quad.fem_arms import tip_axis_pairs
    from softquad.quad.follower_couple import FollowerCoupleTerm
    from softquad.quad.params import load_vehicle
    from softquad.quad.rom_arms import RomArms
    from softquad.reduced.arm_rom import flight_rom
    from softquad.system import System

    params = load_vehicle("pmsq")
    rom = rom or str(flight_rom(level))
    geometry = dataclasses.replace(params.arms.geometry, tip_mass_kg=params.rotor.mass_kg)
    g = np.array([0.0, 0.0, -params.gravity_m_s2])
    model = build_arm_scene(geometry, level, params.arms.materials, n_arms=1, gravity=g).model
    probe = model.probes[0]
    sizes = [b.mesh.n_nodes for b in model.bodies]
    off = dict(zip([b.name for b in model.bodies], np.cumsum([0, *sizes[:-1]]), strict=True))
    local = np.asarray(probe.frame_nodes)
    pairs = tip_axis_pairs(model.body(probe.body).mesh.points, local) + off[probe.body]
    nodes = local + off[probe.body]
    system = System(
        model, extra_terms=[FollowerForceTerm("t", 0, nodes, pairs), FollowerCoupleTerm("q", 1, nodes, pairs)]
    )
    T = params.paper_total_mass_kg * params.gravity_m_s2 / 4
    Q = params.rotor.torque_to_thrust_m * T  # arm 1 spins +1
    state = system.rest_state()
    t0 = time.perf_counter()
    for s in np.linspace(0.25, 1.0, 4):
        state, report = Static().step(system, state, Control(np.zeros(4), s * np.array([T, Q])), 0.0)
        report.raise_for_status()
    fem_s = time.perf_counter() - t0
    X = system.rest_positions
    fem = (state.positions[nodes] - X[nodes]).mean(axis=0)
    arms = RomArms(params, level=level, rom=rom)
    t0 = time.perf_counter()
    arms.settle(HubMotion(gravity=g), np.full(4, T), params.arms.spin_directions * Q, np.zeros((4, 4)))
    rom_s = time.perf_counter() - t0
    x = arms.model.positions(arms.a[0])
    got = (x[nodes] - X[nodes]).mean(axis=0)
    ops = arms.ops  # the M-orthogonal projection with the flight arm's own mass
    du = (state.positions - ops.x0).ravel()
    a_best = np.linalg.solve(ops.reduced_mass, arms.model.V.T @ (arms.system.mass_full @ du))
    proj = arms.model.positions(a_best)
    best = (proj[nodes] - X[nodes]).mean(axis=0)
    out = {
        "level": level,
        "rom": rom,
        "modes": arms.r,
        "fem_tip_mm": (1e3 * fem).tolist(),
        "rom_tip_mm": (1e3 * got).tolist(),
        "rom_error_pct": float(100 * np.linalg.norm(got - fem) / np.linalg.norm(fem)),
        "projection_error_pct": float(100 * np.linalg.norm(best - fem) / np.linalg.norm(fem)),
        "fem_static_s": fem_s,
        "rom_settle_s": rom_s,
    }
    print(json.dumps(out, indent=1))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="hover-morphing")
    ap.add_argument("--level", default="tiny")
    ap.add_argument("--rom", default=None, help="ROM folder (default: the flight ROM of the level)")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated s per run")
    ap.add_argument("--rates", type=float, nargs="+", default=[500.0, 250.0, 100.0, 50.0])
    ap.add_argument("--out", type=Path, default=Path("runs/bench_flight_rom"))
    ap.add_argument("--static", action="store_true", help="the hover static check against the FEM instead")
    args = ap.parse_args(argv)
    if args.static:
        static_check(args.level, args.rom)
        return 0
    from softquad.quad.runner import run_scenario

    rows = []
    ref = None
    for rate in args.rates:
        out = args.out / f"rate{rate:g}"
        load0 = os.getloadavg()[0]
        cpu0 = time.process_time()
        s = run_scenario(
            args.scenario,
            out,
            arms="rom",
            level=args.level,
            duration=args.duration,
            plots=False,
            arm_rate_hz=rate,
            rom=args.rom,
        )
        cpu = time.process_time() - cpu0
        traj = read_csv(out / "trajectory.csv")
        row = {
            "arm_rate_hz": rate,
            "wall_s_per_simulated_s": s["wall_s_per_simulated_s"],
            "cpu_s_per_simulated_s": s["cpu_s_per_simulated_s"],
            "setup_wall_s": s["setup_time_s"],
            "total_cpu_s": cpu,
            "load_average_1min": load0,
            "max_position_error_m": s["max_position_error_m"],
            "max_tip_deflection_m": s["max_tip_deflection_m"],
        }
        if ref is None:
            ref = traj
        else:
            pos = np.stack([traj[c] - ref[c] for c in ("x_m", "y_m", "z_m")], axis=1)
            tips = np.stack(
                [traj[f"tip{k}_d{c}_m"] - ref[f"tip{k}_d{c}_m"] for k in range(1, 5) for c in "xyz"], 1
            )
            row["max_position_difference_m"] = float(np.linalg.norm(pos, axis=1).max())
            row["max_attitude_difference_deg"] = float(attitude_difference_deg(traj, ref).max())
            row["max_tip_difference_m"] = float(np.abs(tips).max())
        rows.append(row)
        print(json.dumps(row), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(
        json.dumps({"args": vars(args) | {"out": str(args.out)}, "rows": rows}, indent=2)
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
