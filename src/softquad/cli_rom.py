"""`softquad rom build|info`: train and inspect reduced-order arm models (docs/reduced.md).

softquad rom build --level coarse --order 1 --out DIR [--p-max-kpa 90] [--seed 0] [--workers N]
softquad rom info DIR
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

__all__ = ["add_rom_parser"]


def add_rom_parser(subparsers) -> None:
    """Add the `rom` command to the `softquad` parser's subparsers."""
    from softquad.reduced.arm_rom import DEFAULT_BUILD as B
    from softquad.reduced.arm_rom import DEFAULT_BUILD_ORDER2 as B2
    from softquad.reduced.arm_rom import DEFAULT_TRAINING as T
    from softquad.reduced.arm_rom import DEFAULT_TRAINING_ORDER2 as T2

    p = subparsers.add_parser("rom", help="build or inspect a reduced-order arm model")
    sub = p.add_subparsers(dest="rom_command", required=True)
    b = sub.add_parser("build", help="train a reduced model on full FEM runs and write it to DIR")
    b.add_argument(
        "--level", default="coarse", help="arm mesh level: tiny | coarse | medium | paper (coarse)"
    )
    b.add_argument("--order", type=int, default=1, choices=(1, 2), help="1: 4-node tets, 2: 10-node tets (1)")
    b.add_argument("--materials", default="paper", help="material preset: paper | physical (paper)")
    b.add_argument("--out", type=Path, required=True, metavar="DIR", help="model folder to write")
    b.add_argument(
        "--p-max-kpa",
        type=float,
        default=None,
        help=f"training pressures in [0, Pmax] kPa ({T.p_max_pa / 1e3:g} for order 1, "
        f"{T2.p_max_pa / 1e3:g} for order 2: the quadratic arm's cavities snap through near 62 kPa)",
    )
    b.add_argument("--seed", type=int, default=T.seed, help=f"random seed of the training inputs ({T.seed})")
    b.add_argument(
        "--sequences", type=int, default=T.n_sequences, help=f"random pressure sequences ({T.n_sequences})"
    )
    b.add_argument(
        "--sequence-s",
        type=float,
        default=T.sequence_s,
        help=f"length of each sequence, s ({T.sequence_s:g})",
    )
    b.add_argument("--dt", type=float, default=T.dt_s, help=f"training time step, s ({T.dt_s:g})")
    b.add_argument(
        "--hub-sequences",
        type=int,
        default=T.n_hub_sequences,
        help=f"sequences with a hub acceleration ({T.n_hub_sequences})",
    )
    b.add_argument(
        "--workers", type=int, default=T.workers, help=f"processes for the training runs ({T.workers})"
    )
    b.add_argument(
        "--pod-tolerance",
        type=float,
        default=None,
        help=f"POD energy tolerance ({B.pod_tolerance:g} for order 1, {B2.pod_tolerance:g} for order 2)",
    )
    b.add_argument("--max-modes", type=int, default=B.max_modes, help="cap on the number of modes (none)")
    b.add_argument(
        "--ecsw-tolerance",
        type=float,
        default=None,
        help=f"ECSW relative residual of the element fit ({B.ecsw_tolerance:g})",
    )
    b.add_argument(
        "--wall-tolerance",
        type=float,
        default=None,
        help=f"ECSW relative residual of each cavity's wall fit ({B.wall_tolerance:g} for order 1, "
        f"{B2.wall_tolerance:g} for order 2)",
    )
    b.add_argument("--overwrite", action="store_true", help="replace DIR if it exists")
    b.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    b.set_defaults(func=_cmd_build)
    i = sub.add_parser("info", help="print a reduced model's sizes, tolerances and training")
    i.add_argument("dir", type=Path, metavar="DIR")
    i.set_defaults(func=_cmd_info)


def _cmd_build(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from softquad.reduced.arm_rom import build_arm_rom, default_build, default_training

    base = default_training(args.order)
    training = replace(
        base,
        p_max_pa=base.p_max_pa if args.p_max_kpa is None else args.p_max_kpa * 1e3,
        seed=args.seed,
        n_sequences=args.sequences,
        sequence_s=args.sequence_s,
        dt_s=args.dt,
        n_hub_sequences=args.hub_sequences,
        workers=args.workers,
    )
    given = {
        "pod_tolerance": args.pod_tolerance,
        "ecsw_tolerance": args.ecsw_tolerance,
        "wall_tolerance": args.wall_tolerance,
    }
    build = replace(
        default_build(args.order),
        max_modes=args.max_modes,
        **{k: v for k, v in given.items() if v is not None},
    )
    out = build_arm_rom(
        args.level,
        args.order,
        args.out,
        args.materials,
        training,
        build,
        show_progress=not args.quiet,
        overwrite=args.overwrite,
    )
    if not args.quiet:
        _print_info(out)
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    _print_info(args.dir)
    return 0


def _print_info(path: Path) -> None:
    from softquad.reduced.model_file import load_reduced_model

    rom = load_reduced_model(path)
    b = rom.training.get("build", {})
    print(f"{path}: {rom.n_modes} modes of {rom.n_reduced} unknowns (POD tolerance {rom.pod_tolerance:g})")
    for name, ws in rom.element_weights.items():
        print(f"  elements {name}: {len(ws.ids)} of {ws.n_total} sampled")
    for name, ws in rom.triangle_weights.items():
        print(f"  {name}: {len(ws.ids)} of {ws.n_total} triangles sampled")
    nan = float("nan")
    print(
        f"  ECSW tolerance {rom.ecsw_tolerance:g}: residual {b.get('ecsw_relative_residual', nan):.2e} "
        f"(elements), {b.get('wall_relative_residual', nan):.2e} (walls)"
    )
    print(
        f"  model hash {rom.model_hash.total[:16]}; snapshots {rom.training.get('snapshots')}; "
        f"offline s: {json.dumps(rom.training.get('offline_s', {}))}"
    )
