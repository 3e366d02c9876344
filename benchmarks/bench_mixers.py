"""Fixed vs morphing vs compliant mixer on the realistic (coarse) arms: issue 8's comparison.

Flies each scenario with ROM arms (the flight ROM of the level, built on first use) for each
mixer, one run at a time, and prints the figures of merit from each run's summary.json:

    python benchmarks/bench_mixers.py [--level coarse] [--duration 3] [--arm-rate 100]
        [--scenarios hover hover-morphing asymmetric-morph yaw] [--mixers fixed morphing compliant]
        [--out runs/bench_mixers]

A run that fails (a ROM solve that does not converge once the vehicle has diverged) is listed
with its error. The rotor tilt and offset columns are the largest over the run (rotor axis
from body z; rotor point from its nominal point, both from their own centre of mass).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from softquad.errors import SoftquadError
from softquad.quad.runner import run_scenario

COLUMNS = (
    ("rms_position_error_m", "rms pos err (m)", "{:.3g}"),
    ("max_position_error_m", "max pos err (m)", "{:.3g}"),
    ("rms_attitude_error_deg", "rms att err (deg)", "{:.3g}"),
    ("max_attitude_error_deg", "max att err (deg)", "{:.3g}"),
    ("peak_thrust_n", "peak thrust (N)", "{:.3f}"),
    ("saturated_fraction", "saturated (fraction of steps)", "{:.3f}"),
    ("max_rotor_tilt_deg", "max rotor tilt (deg)", "{:.1f}"),
    ("max_rotor_offset_m", "max rotor offset (m)", "{:.4f}"),
    ("cpu_s_per_simulated_s", "CPU s / simulated s", "{:.1f}"),
)


def fly_all(args) -> list[dict]:
    rows = []
    for scenario in args.scenarios:
        for mixer in args.mixers:
            out = Path(args.out) / f"{scenario}-{mixer}"
            start = time.perf_counter()
            try:
                summary = run_scenario(
                    scenario,
                    out,
                    mixer=mixer,
                    arms="rom",
                    duration=args.duration,
                    plots=False,
                    level=args.level,
                    arm_rate_hz=args.arm_rate,
                )
                summary["error"] = None
            except SoftquadError as exc:
                summary = {"scenario": scenario, "mixer": mixer, "error": f"{type(exc).__name__}: {exc}"}
            summary["bench_wall_s"] = time.perf_counter() - start
            rows.append(summary)
            print(f"  {scenario} / {mixer}: {time.perf_counter() - start:.0f} s wall", flush=True)
    return rows


def table(rows: list[dict]) -> str:
    head = ["scenario", "mixer", *(c[1] for c in COLUMNS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r.get("error"):
            cells = [r["scenario"], r["mixer"], f"failed: {r['error'][:160]}"] + [""] * (len(COLUMNS) - 1)
        else:
            cells = [r["scenario"], r["mixer"], *(fmt.format(r[key]) for key, _, fmt in COLUMNS)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--level", default="coarse", help="arm mesh level (default coarse)")
    p.add_argument("--duration", type=float, default=3.0, help="simulated seconds per run (default 3)")
    p.add_argument("--arm-rate", type=float, default=100.0, help="ROM arm steps per s (default 100)")
    p.add_argument("--scenarios", nargs="+", default=["hover", "hover-morphing", "asymmetric-morph", "yaw"])
    p.add_argument("--mixers", nargs="+", default=["fixed", "morphing", "compliant"])
    p.add_argument("--out", default="runs/bench_mixers", help="run folders (default runs/bench_mixers)")
    args = p.parse_args(argv)
    rows = fly_all(args)
    print(
        f"\nROM arms, level {args.level}, {args.duration:g} s simulated per run, arms at "
        f"{args.arm_rate:g} Hz, 500 Hz control\n"
    )
    print(table(rows))
    Path(args.out).mkdir(parents=True, exist_ok=True)
    (Path(args.out) / "bench_mixers.json").write_text(json.dumps(rows, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
