"""The default PI scheme's tip between FEM steps, against the controller-rate reference.

    python benchmarks/pi_predictor_rows.py --reference REF/pi/Q1/pi.csv --out DIR
        [--level coarse] [--quadrant Q1] [--pressure-scale 61617.9165493698] [--pi-fem-dt 1.0]

`softquad reproduce` writes a PI row per FEM step, where the quasi-static scheme's tip is the
FEM's own; between FEM steps the controller sees the first-order prediction p_FEM + J (P - P_FEM)
(softquad.plants.quasi_static), which no row shows. This runs the quadrant with the default
scheme (pi_control.run_pi_quadrant, the FEM every --pi-fem-dt) writing a row at every control
step instead, i.e. the tip the controller saw, and compares it with the reference run's pi.csv
(the FEM at every control step: `softquad run pi ... --pi-fem-dt 0.001 --hold-factor`) by
softquad.experiments.pi_reference.compare_pi. Prints the comparison as JSON and the report's
section; writes DIR/pi.csv, DIR/summary.json and DIR/comparison.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--reference", type=Path, required=True, help="the reference run's pi.csv")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--level", default="coarse")
    p.add_argument("--order", type=int, default=1, choices=(1, 2))
    p.add_argument("--quadrant", default="Q1")
    p.add_argument("--pressure-scale", type=float, default=61617.9165493698, help="Pa per scene value")
    p.add_argument("--pi-fem-dt", type=float, default=1.0)
    p.add_argument("--pi-max-time", type=float, default=600.0)
    args = p.parse_args(argv)

    from softquad.experiments import pi_control
    from softquad.experiments.arm_plant import build_arm_plant
    from softquad.experiments.config import ExperimentConfig
    from softquad.experiments.pi_reference import compare_pi, comparison_section, reference_scheme, run_scheme
    from softquad.experiments.reproduce import pi_params
    from softquad.files import write_json
    from softquad.paper import QUADRANT_TARGETS_M
    from softquad.simulate.recorders import CsvRecorder

    class EveryControlStep(CsvRecorder):  # a row at every control step, whatever `every` says
        def __init__(self, *a, **k):
            k["every"] = 1
            super().__init__(*a, **k)

    pi_control.CsvRecorder = EveryControlStep  # type: ignore[misc]
    cfg = ExperimentConfig(
        level=args.level,
        order=args.order,
        quadrants=(args.quadrant,),
        pa_per_value=args.pressure_scale,
        pi_fem_dt_s=args.pi_fem_dt,
        pi_max_time_s=args.pi_max_time,
        write_vtu=False,
        convergence=False,
    )
    params, _ = pi_params(args.pressure_scale)
    plant = build_arm_plant(cfg)
    gravity = plant.equilibrium(load_steps=2)
    s = pi_control.run_pi_quadrant(
        plant, cfg, params, args.quadrant, QUADRANT_TARGETS_M[args.quadrant], args.out, gravity
    )
    write_json(args.out / "summary.json", s.to_dict())
    ref_summary = args.reference.parent / "summary.json"
    c = compare_pi(
        args.out / "pi.csv",
        args.reference,
        params.p_max_pa,
        reference_summary=json.loads(ref_summary.read_text()) if ref_summary.is_file() else None,
    )
    info = {
        "quadrant": args.quadrant,
        "scheme": run_scheme(cfg, params.dt_s) + " (a row at every control step: the tip the controller saw)",
        "reference_scheme": reference_scheme(params.dt_s),
        "comparison": c.to_dict(),
    }
    write_json(args.out / "comparison.json", info)
    print(json.dumps(c.to_dict(), indent=1))
    print(comparison_section(info))
    print(f"wall: {s.wall_s:.1f} s")


if __name__ == "__main__":
    main()
