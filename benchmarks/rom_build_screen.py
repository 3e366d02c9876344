"""Screen reduced-model build settings on one set of training snapshots (no FEM re-run).

    python benchmarks/rom_build_screen.py --rom DIR --check RUN/rom_check.json [--order 2]

DIR is a built model folder with its snapshots.npz (`softquad rom build`, or the cached default
ROM); RUN/rom_check.json is a ROM reproduce run's static check, which holds the full FEM's tip
at each case's pressures. For each setting of SETTINGS the model is rebuilt from DIR's snapshots
(POD + ECSW, seconds), each case is solved with it (reduced statics from its own gravity
equilibrium) and its tip error is printed in % of the FEM tip displacement, the measure of the
report's ROM check. This is the screen behind docs/reduced.md, "The quadratic arm's model".
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from softquad.errors import ConvergenceError
from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.config import ExperimentConfig
from softquad.reduced.arm_rom import _arm_system
from softquad.reduced.build import BuildConfig, build_reduced_model
from softquad.reduced.model_file import save_reduced_model
from softquad.reduced.training import ArmSpec

#: (POD tolerance, element fit, wall fit) screened.
SETTINGS = (
    (1e-6, 5e-3, 5e-3),
    (1e-8, 5e-3, 5e-3),
    (1e-8, 2e-3, 5e-3),
    (1e-8, 2e-3, 2e-3),
    (1e-8, 5e-3, 1e-3),
    (1e-9, 5e-3, 1e-3),
    (1e-10, 5e-3, 1e-3),
)


def tip_errors(rom_dir: Path, order: int, cases: list[dict]) -> list[float]:
    """Tip error (% of the FEM tip displacement) of the model in rom_dir at each case."""
    plant = build_arm_plant(ExperimentConfig(order=order, plant="rom", rom=str(rom_dir)), show_progress=False)
    a_g = plant.reduced_from_state(plant.equilibrium(load_steps=2))[0][:1]
    out = []
    for c in cases:
        p = np.asarray(c["pressures_pa"], float)
        try:
            a = a_g if not np.any(p) else plant.equilibrium_reduced(p, np.repeat(a_g, plant.n_arms, 0), 3)
        except ConvergenceError:
            out.append(float("nan"))
            continue
        tip, fem = plant.model.tip_displacements(a[0])[0], np.asarray(c["fem_tip_m"])
        out.append(float(100 * np.linalg.norm(tip - fem) / np.linalg.norm(fem)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rom", type=Path, required=True, help="model folder with snapshots.npz")
    ap.add_argument("--check", type=Path, required=True, help="a ROM run's rom_check.json")
    ap.add_argument("--order", type=int, default=2, choices=(1, 2))
    args = ap.parse_args()
    meta = json.loads((args.rom / "rom.json").read_text())["training"]
    arm = ArmSpec(**meta["arm"])
    cases = [c for c in json.loads(args.check.read_text())["cases"] if "fem_tip_m" in c]
    system = _arm_system(arm)
    with np.load(args.rom / "snapshots.npz") as d:
        snapshots = d["u"].copy()
    print(
        "| POD | element fit | wall fit | modes | sampled elements / triangles | "
        + " | ".join(c["case"] for c in cases)
        + " |"
    )
    print("|---" * (5 + len(cases)) + "|")
    for pod, el, wall in SETTINGS:
        cfg = BuildConfig(pod_tolerance=pod, ecsw_tolerance=el, wall_tolerance=wall)
        rom = build_reduced_model(system, snapshots, cfg, training=meta)
        with tempfile.TemporaryDirectory() as tmp:
            save_reduced_model(Path(tmp) / "rom", rom)
            try:
                errs = [f"{e:.2f}" for e in tip_errors(Path(tmp) / "rom", args.order, cases)]
            except ConvergenceError as exc:  # the gravity equilibrium itself
                errs = [f"failed: {str(exc).splitlines()[0][:60]}"] + [""] * (len(cases) - 1)
        n_el = sum(len(w.ids) for w in rom.element_weights.values())
        n_tri = sum(len(w.ids) for w in rom.triangle_weights.values())
        print(
            f"| {pod:g} | {el:g} | {wall:g} | {rom.n_modes} | {n_el} / {n_tri} | " + " | ".join(errs) + " |"
        )


if __name__ == "__main__":
    main()
