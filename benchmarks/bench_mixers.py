"""Fixed vs morphing vs compliant mixer on the realistic (coarse) arms: issue 8's comparison.

Flies each scenario with ROM arms (the flight ROM of the level, built on first use) for each
mixer, one run at a time, and prints the figures of merit from each run's summary.json:

    python benchmarks/bench_mixers.py [--level coarse] [--duration 3] [--arm-rate 100]
        [--scenarios hover hover-morphing asymmetric-morph yaw hover-morphing-20kpa ...]
        [--mixers fixed morphing compliant]
        [--out runs/bench_mixers]
    python benchmarks/bench_mixers.py --yaw-offset [--yaw-bandwidths 0 5] [--duration 2]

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


#: Variants of the packaged scenarios inside what the coarse flight ROM can fly: the hover trim
#: with all cavities at 65 kPa has no solution there (the pair split grows with the pressure:
#: 2.86 / 2.48 N at 15 kPa, 3.65 / 1.74 N at 45 kPa), and 130 kPa is beyond the ROM's 90 kPa
#: training (an element inverts). name: (packaged scenario, {old TOML text: new}).
VARIANTS = {
    "hover-morphing-20kpa": (
        "hover-morphing",
        {"amplitude_pa = 6.5e4": "amplitude_pa = 2.0e4", "offset_pa = 6.5e4": "offset_pa = 2.0e4"},
    ),
    "asymmetric-morph-60kpa": ("asymmetric-morph", {"[0.0, 1.3e5, 0.0, 1.3e5]": "[0.0, 6.0e4, 0.0, 6.0e4]"}),
}


def scenario_source(name: str, out: Path) -> str | Path:
    """A packaged scenario's name, or the TOML of a VARIANTS entry written under out."""
    if name not in VARIANTS:
        return name
    from softquad.quad.scenario import SCENARIO_DIR

    base, edits = VARIANTS[name]
    text = (SCENARIO_DIR / f"{base}.toml").read_text()
    for old, new in edits.items():
        if old not in text:
            raise SystemExit(f"variant {name}: {old!r} is not in {base}.toml any more")
        text = text.replace(old, new)
    text = text.replace(f'name = "{base}"', f'name = "{name}"')
    path = out / "scenarios" / f"{name}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def fly_all(args) -> list[dict]:
    rows = []
    for scenario in args.scenarios:
        source = scenario_source(scenario, Path(args.out))
        for mixer in args.mixers:
            out = Path(args.out) / f"{scenario}-{mixer}"
            start = time.perf_counter()
            try:
                summary = run_scenario(
                    source,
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


def yaw_offset_runs(args) -> list[dict]:
    """Hover from a 3 deg yaw offset with the yaw loop's bandwidth set to each of
    args.yaw_bandwidths (rad/s: k_R = J_zz w^2, k_omega = 2 (0.9) w J_zz, the TOML's rule; 0:
    the TOML's gains), each mixer, coarse ROM arms; one trim, reset between runs."""
    import dataclasses

    import numpy as np

    from softquad.quad.flight import fly
    from softquad.quad.params import load_vehicle
    from softquad.quad.rom_arms import RomArms
    from softquad.quad.trajectory import Hover
    from softquad.quad.vehicle import Quadrotor
    from softquad.reduced.arm_rom import flight_rom

    base = load_vehicle("pmsq")
    rom = flight_rom(args.level, show_progress=False)
    every = int(round(base.control.rate_hz / args.arm_rate))
    rows = []
    for w in args.yaw_bandwidths:
        params = base
        if w > 0:
            J = Quadrotor(base).control_inertia[2, 2]
            k_R, k_w = base.control.k_R.copy(), base.control.k_omega.copy()
            k_R[2], k_w[2] = J * w**2, 2 * 0.9 * w * J
            gains = dataclasses.replace(base.control, k_R=k_R, k_omega=k_w)
            params = dataclasses.replace(base, control=gains)
        quad = Quadrotor(params, RomArms(params, level=args.level, rom=rom, arm_every=every))
        start = quad.hover_state(np.array([0.0, 0.0, 1.0]), np.radians(3.0))
        for mixer in args.mixers:
            quad.reset(start)
            cpu = time.process_time()
            row = {"yaw_bandwidth_rad_s": w, "mixer": mixer, "error": None}
            try:
                log = fly(quad, Hover(np.array([0.0, 0.0, 1.0]), 0.0), args.duration, mixer)
                yaw = np.degrees(2 * np.arctan2(log.quaternion[:, 3], log.quaternion[:, 0]))
                row.update(
                    max_attitude_error_deg=float(log.attitude_error_deg.max()),
                    final_yaw_deg=float(yaw[-1]),
                    max_position_error_m=float(log.position_error_m.max()),
                    saturated_fraction=float(log.saturated.mean()),
                    peak_thrust_n=float(log.rotor_thrusts_n.max()),
                )
            except SoftquadError as exc:
                row["error"] = f"{type(exc).__name__}: {exc}"
            row["cpu_s"] = time.process_time() - cpu
            rows.append(row)
            print(f"  yaw offset, w = {w:g} rad/s / {mixer}: {row['cpu_s']:.0f} s CPU", flush=True)
    return rows


def yaw_offset_table(rows: list[dict]) -> str:
    head = ["yaw loop (rad/s)", "mixer", "max att err (deg)", "final yaw (deg)", "max pos err (m)"]
    head += ["saturated (fraction)", "peak thrust (N)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        w = "TOML (21)" if r["yaw_bandwidth_rad_s"] == 0 else f"{r['yaw_bandwidth_rad_s']:g}"
        if r["error"]:
            cells = [w, r["mixer"], f"failed: {r['error'][:120]}", "", "", "", ""]
        else:
            cells = [w, r["mixer"], f"{r['max_attitude_error_deg']:.3g}", f"{r['final_yaw_deg']:.3g}"]
            cells += [f"{r['max_position_error_m']:.3g}", f"{r['saturated_fraction']:.3f}"]
            cells += [f"{r['peak_thrust_n']:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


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
    p.add_argument(
        "--scenarios",
        nargs="+",
        default=["hover", "hover-morphing", "asymmetric-morph", "yaw", *VARIANTS],
        help=f"packaged scenario names or the variants {list(VARIANTS)}",
    )
    p.add_argument("--mixers", nargs="+", default=["fixed", "morphing", "compliant"])
    p.add_argument("--out", default="runs/bench_mixers", help="run folders (default runs/bench_mixers)")
    p.add_argument(
        "--yaw-offset",
        action="store_true",
        help="instead: hover from a 3 deg yaw offset, for each --yaw-bandwidths (rad/s; 0: the TOML's)",
    )
    p.add_argument("--yaw-bandwidths", nargs="+", type=float, default=[0.0, 5.0])
    args = p.parse_args(argv)
    if args.yaw_offset:
        yaw_rows = yaw_offset_runs(args)
        print(f"\nHover from a 3 deg yaw offset, ROM arms, level {args.level}, {args.duration:g} s\n")
        print(yaw_offset_table(yaw_rows))
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "bench_mixers_yaw_offset.json").write_text(json.dumps(yaw_rows, indent=2) + "\n")
        return 0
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
