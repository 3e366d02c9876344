"""The reduced arm's dynamic error against the full FEM on the paper's experiments.

    python benchmarks/rom_vs_fem.py --rom-run RUN_ROM --fem-run RUN_FEM [--p-max-kpa P]

RUN_ROM is a `softquad reproduce` (or `run`) folder on the ROM, RUN_FEM one on the full FEM of
the same arm at the same pressure scale (--pressure-scale from RUN_ROM's calibration.json):
for the periodic experiment the same dt; for PI the FEM at every control step (--pi-fem-dt
below the control step, --hold-factor for speed), which may be cut short: the comparison runs
over the common time range. For each experiment present in both, the tip deviation
|d_rom - d_fem| (max and RMS, in mm and in % of the FEM's largest tip excursion) and the
largest pressure deviation, from experiments.pi_reference.compare_pi (the periodic CSV has the
same time, pressure and tip columns). This is the measurement behind the default order-2 ROM's
documented accuracy (experiments/rom_info.py, docs/reduced.md).

The commands of the 2026-12-16 measurement (coarse tet10, 45000.68 Pa per scene value):

    softquad reproduce --out runs/rom                                  # the default: the ROM
    softquad run periodic --order 2 --hold-factor --no-vtu --no-convergence \\
        --pressure-scale 45000.68295967495 --out runs/fem
    softquad run pi --order 2 --quadrants Q1 --pi-fem-dt 0.001 --hold-factor --no-vtu \\
        --no-convergence --pressure-scale 45000.68295967495 --out runs/fem_pi
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from softquad.experiments.pi_reference import compare_pi
from softquad.simulate.recorders import read_csv


def _pmax(run: Path, given_kpa: float | None) -> float:
    if given_kpa is not None:
        return given_kpa * 1e3
    cal = json.loads((run / "calibration.json").read_text())
    return 1.3 * float(cal["pa_per_value"])


def volume_error(rom_csv: Path, fem_csv: Path) -> float:
    """max over the common rows and cavities of |V_rom / V_fem - 1| (NaN without volumes)."""
    r, f = read_csv(rom_csv), read_csv(fem_csv)
    cols = [f"V{i}_m3" for i in range(1, 5)]
    if not all(c in r and c in f for c in cols):
        return float("nan")
    t = r["time_s"][(r["time_s"] >= f["time_s"][0]) & (r["time_s"] <= f["time_s"][-1])]
    err = [np.interp(t, r["time_s"], r[c]) / np.interp(t, f["time_s"], f[c]) - 1.0 for c in cols]
    return float(np.abs(err).max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rom-run", type=Path, required=True)
    ap.add_argument("--fem-run", type=Path, nargs="+", required=True, help="one or more FEM run folders")
    ap.add_argument("--p-max-kpa", type=float, default=None, help="Pmax (default: 1.3 x the ROM run's scale)")
    args = ap.parse_args()
    p_max = _pmax(args.rom_run, args.p_max_kpa)
    pairs = [("periodic", Path("periodic") / "periodic.csv")]
    pairs += [(f"PI {q}", Path("pi") / q / "pi.csv") for q in ("Q1", "Q2", "Q3", "Q4")]
    print(
        "| experiment | common range (s) | FEM excursion (mm) | tip max (mm) | tip max (%) | tip RMS (%) "
        "| max dP (kPa) | volume max (%) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for label, rel in pairs:
        rom_csv = args.rom_run / rel
        fem_csv = next((f / rel for f in args.fem_run if (f / rel).is_file()), None)
        if not rom_csv.is_file() or fem_csv is None:
            continue
        c = compare_pi(rom_csv, fem_csv, p_max, run_summary={}, reference_summary={})
        print(
            f"| {label} | {c.t_start_s:.1f}-{c.t_end_s:.1f} | {c.tip_excursion_m * 1e3:.2f} | "
            f"{c.tip_dev_max_m * 1e3:.3f} | {100 * c.tip_dev_max_rel:.2f} | {100 * c.tip_dev_rms_rel:.2f} | "
            f"{max(c.pressure_dev_max_pa) / 1e3:.2f} | {100 * volume_error(rom_csv, fem_csv):.2f} |"
        )


if __name__ == "__main__":
    main()
