"""`softquad solve SCENE.toml --out DIR`: run a scene file and write its results.

Exit status: 0 completed; 2 bad scene (SceneError: the message names the key and the fix);
1 the solve failed (e.g. Newton did not converge; the rows written so far are kept and
DIR/summary.json says "failed").
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from softquad.errors import SceneError, SoftquadError

__all__ = ["add_solve_parser", "configure_solve_parser", "main", "run_solve"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_SCENE = 0, 1, 2


def configure_solve_parser(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("scene", type=Path, help="scene file (TOML); paths in it are relative to it")
    p.add_argument(
        "--out",
        "-o",
        type=Path,
        default=None,
        help="output folder (default: <scene folder>/out_<scene name>)",
    )
    p.add_argument("--quiet", "-q", action="store_true", help="no progress bar")
    p.set_defaults(func=run_solve)
    return p


def add_solve_parser(subparsers) -> argparse.ArgumentParser:
    """Add the `solve` subcommand to an argparse subparsers object; returns its parser."""
    p = subparsers.add_parser(
        "solve",
        help="run a scene file (static or dynamic) and write probes.csv, a PVD series, ...",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    return configure_solve_parser(p)


def run_solve(args: argparse.Namespace) -> int:
    """Run `args.scene` into `args.out`; print a one-line result; return the exit status."""
    from softquad.scene import run_scene

    out = args.out
    if out is None:
        out = args.scene.expanduser().resolve().parent / f"out_{args.scene.stem}"
    try:
        result = run_scene(args.scene, out, progress=not getattr(args, "quiet", False))
    except SceneError as exc:
        print(f"softquad solve: bad scene: {exc}", file=sys.stderr)
        return EXIT_BAD_SCENE
    except SoftquadError as exc:
        print(f"softquad solve: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        print(f"softquad solve: partial results in {Path(out).resolve()}", file=sys.stderr)
        return EXIT_FAILED
    s = result.summary
    print(
        f"softquad solve: {s['kind']} run completed, {s['steps_completed']} steps in "
        f"{s['wall_s']:.2f} s; results in {result.out_dir}"
    )
    for i, name in enumerate(result.probe_names):
        u = result.probe_displacements[-1, i]
        print(f"  probe {name}: u = [{u[0]:.6g}, {u[1]:.6g}, {u[2]:.6g}] m")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    p = configure_solve_parser(
        argparse.ArgumentParser(
            prog="softquad solve",
            description=__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
    )
    return run_solve(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(main())
