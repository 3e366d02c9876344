"""The `softquad` command.

softquad reproduce [--out DIR] [--level coarse] [--arms 1|4] ...   the paper's experiments
softquad reproduce --resume DIR                                    continue an interrupted run
softquad run periodic|pi [--out DIR] ...                           one experiment
softquad run|reproduce ... --plant rom [--rom DIR]                 on the reduced-order arm
softquad solve scene.toml --out DIR                                a user scene (TOML)
softquad mesh [--level paper]                                      arm mesh counts
softquad rom build|info ...                                        reduced-order arm models
"""

from __future__ import annotations

import argparse
import sys
from datetime import datetime
from pathlib import Path

from softquad.errors import ControlError, MaterialError, MeshError, SceneError, SoftquadError

#: Errors that mean the input is wrong (exit 2), as opposed to a solve that failed (exit 1).
BAD_INPUT = (SceneError, MeshError, MaterialError, ControlError)


def _experiment_args(p: argparse.ArgumentParser, reproduce: bool = False) -> None:
    from softquad.experiments.config import ExperimentConfig

    # the defaults live in one place: the config (reproduce's own in REPRODUCE_DEFAULTS)
    d = ExperimentConfig.for_reproduce() if reproduce else ExperimentConfig()
    p.add_argument("--out", type=Path, default=None, help="run folder (default runs/<time>)")
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="DIR",
        help="continue the interrupted run in DIR (its config.json is used)",
    )
    p.add_argument("--level", help=f"arm mesh level: tiny | coarse | medium | paper ({d.level})")
    p.add_argument("--materials", help=f"material preset: paper | physical ({d.materials})")
    p.add_argument("--order", type=int, choices=(1, 2), help=f"1: 4-node tets, 2: 10-node tets ({d.order})")
    p.add_argument(
        "--arms",
        type=int,
        choices=(1, 4),
        dest="n_arms",
        help=f"1 arm or the 4-arm quadrotor scene ({d.n_arms})",
    )
    p.add_argument(
        "--conforming",
        action="store_true",
        default=None,
        help="one conforming mesh instead of the tie-coupled spine and actuator",
    )
    p.add_argument(
        "--pressure-scale",
        type=float,
        dest="pa_per_value",
        metavar="PA_PER_VALUE",
        help="Pa per SOFA scene pressure value (default: calibrate to the paper's 5 cm)",
    )
    p.add_argument(
        "--periods",
        type=float,
        dest="periodic_periods",
        help=f"periodic: number of periods ({d.periodic_periods})",
    )
    p.add_argument(
        "--periodic-dt",
        type=float,
        dest="periodic_dt_s",
        help=f"periodic: time step in s ({d.periodic_dt_s})",
    )
    p.add_argument(
        "--frequency",
        type=float,
        dest="periodic_frequency_hz",
        metavar="HZ",
        help=f"periodic: signal frequency f in Hz ({d.periodic_frequency_hz})",
    )
    p.add_argument(
        "--amplitude",
        type=float,
        dest="periodic_amplitude",
        metavar="VALUE",
        help=f"periodic: amplitude A in scene pressure values ({d.periodic_amplitude})",
    )
    p.add_argument(
        "--offset",
        type=float,
        dest="periodic_offset",
        metavar="VALUE",
        help=f"periodic: offset P0 in scene pressure values ({d.periodic_offset})",
    )
    p.add_argument(
        "--plant",
        choices=("fem", "rom"),
        help=f"fem: the full FEM model; rom: the reduced-order model (docs/reduced.md) ({d.plant})",
    )
    p.add_argument(
        "--rom",
        metavar="DIR",
        help="reduced model folder (softquad rom build) for --plant rom; default: the cached "
        "default ROM of the mesh, built on first use",
    )
    p.add_argument(
        "--no-rom-check",
        action="store_false",
        dest="rom_check",
        default=None,
        help="--plant rom: skip the static check of the ROM against the full FEM (about a "
        "minute on the coarse mesh)",
    )
    p.add_argument(
        "--no-convergence",
        action="store_false",
        dest="convergence",
        default=None,
        help="reproduce: skip the report's discretisation table (static solves at the other "
        "element order and the next finer level)",
    )
    p.add_argument(
        "--no-vtu",
        action="store_false",
        dest="write_vtu",
        default=None,
        help="write the time series only, no full-mesh VTU files",
    )
    p.add_argument(
        "--output-every",
        type=int,
        dest="output_every",
        metavar="N",
        help=f"a CSV row every N-th step (periodic) or plant step (PI: FEM step, or control step "
        f"with --plant rom) ({d.output_every})",
    )
    p.add_argument(
        "--pi-fem-dt",
        type=float,
        dest="pi_fem_dt_s",
        help=f"PI: FEM time step in s; the controller runs every control step ({d.pi_fem_dt_s})",
    )
    p.add_argument(
        "--pi-max-time",
        type=float,
        dest="pi_max_time_s",
        help=f"PI: simulated time limit per quadrant in s ({d.pi_max_time_s})",
    )
    p.add_argument("--quadrants", help=f"PI: comma-separated quadrants ({','.join(d.quadrants)})")
    p.add_argument(
        "--pi-reference",
        dest="pi_reference",
        metavar="Q",
        help="PI: run quadrant Q (one of --quadrants) again with the full FEM at every control step "
        "(pi/Q-reference/) and report this run's PI scheme's error against it (none)",
    )
    p.add_argument("--linear-solver", help="pardiso | scipy (default: the best available)")
    p.add_argument(
        "--hold-factor",
        action="store_true",
        dest="hold_factor",
        default=None,
        help="FEM: keep the Newton factorisation across time steps (secant-corrected chord steps "
        "with the factor carried along the node rotations, acceleration predictor); the default "
        "for the FEM plant",
    )
    p.add_argument(
        "--no-hold-factor",
        action="store_false",
        dest="hold_factor",
        default=None,
        help="FEM: a fresh Newton factorisation at every time step instead (slower; the states "
        "agree with the held factor's to the Newton tolerance)",
    )
    p.add_argument(
        "--factor-precision",
        choices=("single", "double"),
        dest="factor_precision",
        help="FEM: precision of the Newton factorisations: single (float32 factors, checked, "
        "float64 where they do not serve; faster) or double; the convergence test is the same "
        f"({d.factor_precision})",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    p.add_argument(
        "--force",
        action="store_true",
        help="run even when the run is estimated beyond 1e6 steps or 20 GB of output",
    )


_CONFIG_ARGS = (
    "level",
    "materials",
    "order",
    "n_arms",
    "conforming",
    "linear_solver",
    "hold_factor",
    "factor_precision",
    "pa_per_value",
    "periodic_periods",
    "periodic_dt_s",
    "pi_fem_dt_s",
    "pi_max_time_s",
    "periodic_frequency_hz",
    "periodic_amplitude",
    "periodic_offset",
    "write_vtu",
    "convergence",
    "output_every",
    "plant",
    "rom",
    "rom_check",
    "pi_reference",
)


def _config(args, reproduce: bool = False):
    from softquad.experiments.config import ExperimentConfig

    changes = {k: getattr(args, k) for k in _CONFIG_ARGS if getattr(args, k) is not None}
    if args.quadrants is not None:
        changes["quadrants"] = tuple(q.strip() for q in args.quadrants.split(",") if q.strip())
    if reproduce:
        if changes.get("hold_factor") and "plant" not in changes:
            changes["plant"] = "fem"  # --hold-factor is a full-FEM option: it asks for that plant
        return ExperimentConfig.for_reproduce(**changes)
    return ExperimentConfig(**changes)


def _out_dir(args) -> Path:
    if args.resume is not None:
        return args.resume
    if args.out is not None:
        return args.out
    return Path("runs") / datetime.now().strftime("%Y%m%d-%H%M%S")


def _cmd_reproduce(args, stages=("periodic", "pi")) -> int:
    from softquad.experiments.reproduce import reproduce

    cfg = None if args.resume else _config(args, reproduce=args.command == "reproduce")
    reproduce(
        _out_dir(args), cfg, resume=args.resume is not None, quiet=args.quiet, stages=stages, force=args.force
    )
    return 0


def _cmd_run(args) -> int:
    return _cmd_reproduce(args, stages=(args.name,))


def _cmd_mesh(args) -> int:
    from softquad.arm.cache import cached_arm_mesh
    from softquad.arm.geometry import ArmGeometry
    from softquad.paper import PAPER_MESH_COUNTS

    m = cached_arm_mesh(ArmGeometry(), args.level, conforming=args.conforming, order=args.order)
    c = m.counts
    p = PAPER_MESH_COUNTS
    print(
        f"arm mesh '{args.level}': actuator {c['actuator_tets']} tets (paper {p['actuator_tets']}), spine "
        f"{c['spine_tets']} tets (paper {p['spine_tets']}), cavity walls {c['cavity_triangles']} triangles "
        f"(paper {p['cavity_triangles']}), {c['nodes']} nodes"
    )
    if args.out is not None:
        from softquad.arm.export import export_arm_mesh

        export_arm_mesh(m, args.out, unit=args.unit)
        print(f"wrote {args.out} (unit {args.unit}; physical groups a scene can name, see examples/pmsq_arm)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from softquad import __version__
    from softquad.cli_fly import add_fly_parser
    from softquad.cli_rom import add_rom_parser
    from softquad.cli_solve import add_solve_parser
    from softquad.sweep.cli import add_sweep_parser

    parser = argparse.ArgumentParser(
        prog="softquad", description="FEM simulation and control of the PMSQ soft arm"
    )
    parser.add_argument("--version", action="version", version=f"softquad {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser(
        "reproduce",
        help="run the paper's experiments and write a report (default: the coarse tet10 arm's "
        "reduced model; --plant fem --order 1 for the full FEM on tet4)",
    )
    _experiment_args(p, reproduce=True)
    p.set_defaults(func=_cmd_reproduce)
    p = sub.add_parser("run", help="run one of the paper's experiments")
    p.add_argument("name", choices=("periodic", "pi"))
    _experiment_args(p)
    p.set_defaults(func=_cmd_run)
    add_solve_parser(sub)
    add_sweep_parser(sub)
    add_fly_parser(sub)
    add_rom_parser(sub)
    p = sub.add_parser("mesh", help="generate (and cache) the arm mesh, print its counts")
    p.add_argument("--level", default="coarse")
    p.add_argument("--order", type=int, default=1, choices=(1, 2))
    p.add_argument("--conforming", action="store_true")
    p.add_argument("--out", type=Path, default=None, metavar="FILE", help="also write it as .msh / .vtu")
    p.add_argument("--unit", default="m", choices=("m", "mm"), help="coordinate unit of --out (m)")
    p.set_defaults(func=_cmd_mesh)
    return parser


#: Exit codes (docs/reliability.md): bad input, a failed solve, interrupted.
EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def _terminate_as_interrupt(signum, frame) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: list[str] | None = None) -> int:
    import signal

    parser = build_parser()
    args = parser.parse_args(argv)
    # SIGTERM (a scheduler, `kill`) is handled like Ctrl-C: results flushed, status written.
    previous = signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    try:
        return int(args.func(args) or 0)
    except BAD_INPUT as exc:
        print(f"softquad: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SoftquadError as exc:
        print(f"softquad: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        out = getattr(args, "resume", None) or getattr(args, "out", None)
        resumable = args.command in ("reproduce", "run")
        cmd = args.command + (f" {args.name}" if args.command == "run" else "")
        hint = f" Continue with: softquad {cmd} --resume {out}" if out and resumable else ""
        print(f"\nsoftquad: interrupted; results so far are on disk.{hint}", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
