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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="hover-morphing")
    ap.add_argument("--level", default="tiny")
    ap.add_argument("--rom", default=None, help="ROM folder (default: the flight ROM of the level)")
    ap.add_argument("--duration", type=float, default=2.0, help="simulated s per run")
    ap.add_argument("--rates", type=float, nargs="+", default=[500.0, 250.0, 100.0, 50.0])
    ap.add_argument("--out", type=Path, default=Path("runs/bench_flight_rom"))
    args = ap.parse_args(argv)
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
