"""`softquad fly SCENARIO --out DIR`: fly the PMSQ through a scenario and write its run folder.

SCENARIO is a name (hover, hover-morphing, step, yaw, asymmetric-morph) or a scenario TOML
(docs/flight.md). The folder gets trajectory.csv, summary.json, the plots and, with
--pvd-rate > 0, vehicle.pvd. Exit status as for the other commands: 0 done, 2 bad input
(SceneError naming the fix), 1 a failed solve, 130 interrupted.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from softquad.quad.allocation import MIXERS

__all__ = ["add_fly_parser", "run_fly"]


def add_fly_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `fly` subcommand to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser(
        "fly",
        help="fly the quadrotor through a scenario (rigid, FEM or quasi-static soft arms)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument("scenario", help="scenario name or TOML file (softquad/quad/data/scenarios)")
    p.add_argument("--out", "-o", type=Path, required=True, help="run folder")
    p.add_argument(
        "--mixer",
        choices=MIXERS,
        default="morphing",
        help="allocation: morphing (the deformed rotor poses, every control step), fixed (the nominal "
        "geometry) or compliant (the settled-arm wrench Jacobian: what the soft arms deliver once "
        "they respond to the thrust change) (morphing)",
    )
    p.add_argument(
        "--arms",
        choices=("fem", "rom", "quasi-static", "rigid"),
        default=None,
        help="arm model (default: quasi-static when the scenario drives the arm pressures, else "
        "rigid; fem: implicit FEM arms every control step; quasi-static: static FEM every "
        "--update-every steps; rom: reduced-order arms, docs/flight.md 'Reduced arms')",
    )
    p.add_argument(
        "--duration", type=float, default=None, metavar="S", help="flight time in s (the scenario's)"
    )
    p.add_argument(
        "--level",
        default="tiny",
        help="arm mesh level for fem / quasi-static / rom (tiny; coarse trims, but its flights "
        "diverge in yaw: docs/flight.md)",
    )
    p.add_argument(
        "--arm-rate",
        type=float,
        default=None,
        metavar="HZ",
        help="rom arms: arm steps per simulated second (default: the control rate, 500); it must "
        "divide the control rate, e.g. 100 or 250",
    )
    p.add_argument(
        "--rom",
        type=Path,
        default=None,
        metavar="DIR",
        help="rom arms: the reduced model folder (default: the flight ROM of --level, built on first use)",
    )
    p.add_argument(
        "--update-every",
        type=int,
        default=10,
        metavar="N",
        help="quasi-static arms: control steps per static solve (10)",
    )
    p.add_argument(
        "--coupling",
        choices=("momentum", "staggered"),
        default="momentum",
        help="soft arms: momentum-consistent (default) or plain staggered hub-arm coupling",
    )
    p.add_argument(
        "--pvd-rate",
        type=float,
        default=10.0,
        metavar="HZ",
        help="vehicle.pvd frames per simulated second (10; 0: none)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress output")
    p.set_defaults(func=run_fly)
    return p


def run_fly(args) -> int:
    import sys

    from softquad.quad.runner import run_scenario
    from softquad.quad.scenario import load_scenario

    morphs = load_scenario(args.scenario).pressure.kind != "none"
    if args.arms is None:  # a morphing scenario on rigid arms would ignore its own pressures
        args.arms = "quasi-static" if morphs else "rigid"
    if args.arms == "rigid" and not args.quiet and morphs:
        print(
            "softquad fly: note: rigid arms ignore the scenario's arm pressures; use --arms "
            "quasi-static or --arms fem to fly the morphing arms",
            file=sys.stderr,
        )
    if args.arms != "rom" and (args.arm_rate is not None or args.rom is not None):
        from softquad.errors import SceneError

        raise SceneError("--arm-rate and --rom apply to --arms rom only")
    summary = run_scenario(
        args.scenario,
        args.out,
        mixer=args.mixer,
        arms=args.arms,
        duration=args.duration,
        plots=not args.no_plots,
        level=args.level,
        update_every=args.update_every,
        coupling=args.coupling,
        pvd_rate_hz=args.pvd_rate,
        progress=not args.quiet,
        arm_rate_hz=args.arm_rate,
        rom=args.rom,
    )
    print(
        f"{summary['scenario']} ({summary['mixer']} mixer, {summary['arms']}): rms position error "
        f"{summary['rms_position_error_m']:.3e} m, rms attitude error "
        f"{summary['rms_attitude_error_deg']:.3f} deg, "
        f"peak thrust {summary['peak_thrust_n']:.2f} N, motor saturated: {summary['motor_saturated']}; "
        f"wall {summary['wall_time_s']:.1f} s; wrote {args.out}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """`fly` on its own (tests; `python -m softquad.cli_fly`): the softquad command's `fly`, with
    its error handling and exit codes (softquad.cli.main)."""
    import sys

    from softquad.cli import main as softquad_main

    return softquad_main(["fly", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    raise SystemExit(main())
