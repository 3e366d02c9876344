"""Which plant an experiment ran on, and how far the reduced model is from the full FEM.

`describe_plant` records the plant of a run (full FEM, or the ROM with its folder, model hash,
basis and sampled sets) for results.json and the report. For the default reduced model of the
coarse order-1 arm it also carries the accuracy measured against the full FEM on held-out
dynamic inputs (docs/reduced.md, "Accuracy against the full FEM").

`rom_static_check` measures, in the run itself, the ROM's error against the full FEM where it
is cheap: static equilibria (a few full Newton solves, no time stepping) under gravity and the
periodic experiment's pressures. The paper's periodic signal (0.05 Hz) and the PI runs are
quasi-static, so these equilibria are the states the experiments pass through.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from softquad.arm.geometry import LEFT_CAVITIES
from softquad.errors import ConvergenceError
from softquad.experiments.config import ExperimentConfig
from softquad.model.state import State

__all__ = [
    "DEFAULT_ROM_ACCURACY",
    "DEFAULT_ROM_ACCURACY_ORDER2",
    "describe_plant",
    "rom_check_pressures",
    "rom_static_check",
]

#: Measured accuracy of the default coarse order-1 ROM (25 modes, ECSW 5e-3) against the full
#: FEM on the same mesh and dt, held-out inputs (docs/reduced.md, bench_rom.py accuracy):
#: (case, largest tip excursion m, tip error max %, tip error RMS % of the excursion, volume max %).
DEFAULT_ROM_ACCURACY: tuple[tuple[str, float, float, float, float], ...] = (
    ("paper eq. 2-3 (A = P0 = 40.1 kPa, 0.05 Hz, 20 s, dt 0.1 s)", 53.1e-3, 7.42, 3.67, 3.19),
    ("A = 25 kPa, P0 = 35 kPa, 0.5 Hz, 4 s, dt 0.02 s", 24.3e-3, 4.49, 2.68, 0.54),
    ("random steps every 0.5 s in [0, Pmax], 5 s, dt 0.02 s", 26.2e-3, 11.98, 2.87, 0.88),
    ("PI quadrant Q1 (300 s, pressures replayed on the FEM)", 16.8e-3, 1.84, 1.39, 0.30),
)


#: The same for the default coarse order-2 ROM (51 modes, walls 1e-3; the `softquad reproduce`
#: default) against the full coarse tet10 FEM at the ROM run's pressure scale (45.0 kPa per
#: value): `python benchmarks/rom_vs_fem.py` (its docstring has the FEM runs' commands). The PI
#: reference is the FEM at every control step, cut short: the case names the range compared.
DEFAULT_ROM_ACCURACY_ORDER2: tuple[tuple[str, float, float, float, float], ...] = (
    ("paper eq. 2-3 (A = P0 = 29.3 kPa, 0.05 Hz, 20 s, dt 0.1 s)", 53.39e-3, 2.65, 0.86, 1.34),
    (
        "PI quadrant Q1, its first 101.6 s (the FEM at every 22.2 ms control step, 4572 steps)",
        3.22e-3,
        5.08,
        3.57,
        float("nan"),
    ),
)

#: The tables by (level, order) of the default models.
_DOCUMENTED: dict[tuple[str, int], tuple[tuple[str, float, float, float, float], ...]] = {
    ("coarse", 1): DEFAULT_ROM_ACCURACY,
    ("coarse", 2): DEFAULT_ROM_ACCURACY_ORDER2,
}


def _is_default_rom(rom, arm: dict) -> bool:
    """Whether `rom` was built with the default settings (arm_rom.default_training / default_build)
    for a coarse paper arm of an order whose accuracy docs/reduced.md measured."""
    from softquad.reduced.arm_rom import default_build, default_training

    order = arm.get("order")
    if not (arm.get("level") == "coarse" and arm.get("materials") == "paper" and order in (1, 2)):
        return False
    build = default_build(order)
    built = rom.training.get("build", {})
    return (
        rom.training.get("inputs") == default_training(order).to_json()
        and rom.pod_tolerance == build.pod_tolerance
        and rom.ecsw_tolerance == build.ecsw_tolerance
        and built.get("wall_tolerance", build.wall_tolerance) == build.wall_tolerance
    )


def describe_plant(plant, config: ExperimentConfig) -> dict:
    """A JSON record of the run's plant: kind, a one-line summary, and for the ROM its folder,
    model hash, sizes and (default ROM) documented accuracy."""
    from softquad.experiments.arm_plant import full_unknowns, is_rom, rom_folder

    if not is_rom(plant):
        return {
            "kind": "fem",
            "summary": f"full FEM ({full_unknowns(plant)} unknowns), implicit Euler with Newton",
        }
    rom = plant.rom
    n_el = sum(len(w.ids) for w in rom.element_weights.values())
    n_el_total = sum(w.n_total for w in rom.element_weights.values())
    n_tri = sum(len(w.ids) for w in rom.triangle_weights.values())
    n_tri_total = sum(w.n_total for w in rom.triangle_weights.values())
    arm = dict(rom.training.get("arm", {}))
    default = _is_default_rom(rom, arm)
    folder = Path(config.rom) if config.rom is not None else rom_folder(config, show_progress=False)
    info = {
        "kind": "rom",
        "rom_dir": str(folder),
        "default_rom": config.rom is None,
        "model_hash": rom.model_hash.total,
        "n_modes": rom.n_modes,
        "n_reduced_full": rom.n_reduced,
        "elements_sampled": n_el,
        "elements_total": n_el_total,
        "triangles_sampled": n_tri,
        "triangles_total": n_tri_total,
        "pod_tolerance": rom.pod_tolerance,
        "ecsw_tolerance": rom.ecsw_tolerance,
        "trained_on": arm,
        "training_p_max_pa": rom.training.get("inputs", {}).get("p_max_pa"),
        "summary": (
            f"reduced-order model ({rom.n_modes} modes of {rom.n_reduced} unknowns per arm; ECSW "
            f"{n_el} of {n_el_total} elements, {n_tri} of {n_tri_total} wall triangles), implicit "
            f"Euler with Newton on the modes; {folder}"
        ),
    }
    table = _DOCUMENTED.get((str(arm.get("level")), int(arm.get("order", 0))), ()) if default else ()
    if table:
        info["documented_accuracy_model"] = f"the default coarse order-{arm['order']} ROM"
        info["documented_accuracy"] = [
            {
                "case": c,
                "excursion_m": e,
                "tip_error_max_pct": m,
                "tip_error_rms_pct": r,
                "volume_error_max_pct": None if math.isnan(v) else v,  # None: not measured (valid JSON)
            }
            for c, e, m, r, v in table
        ]
    return info


def rom_check_pressures(config: ExperimentConfig, pa_per_value: float) -> list[tuple[str, np.ndarray]]:
    """One arm's cavity pressures (Pa) of the static check: gravity alone, the periodic signal's
    start (P0 in all four) and its extreme (P0 + A in the left pair 2, 4; P0 - A, at least 0, in
    the right pair 1, 3)."""
    p0 = config.periodic_offset * pa_per_value
    a = config.periodic_amplitude * pa_per_value
    left = np.zeros(4, bool)
    left[[c - 1 for c in LEFT_CAVITIES]] = True
    extreme = np.where(left, p0 + a, max(p0 - a, 0.0))
    return [("gravity", np.zeros(4)), ("P0 in all cavities", np.full(4, p0)), ("periodic extreme", extreme)]


def rom_static_check(plant, gravity_state: State, cases: list[tuple[str, np.ndarray]]) -> dict:
    """The ROM's static tip and volume error against the full FEM on one arm, for each case's
    pressures (with gravity); both solved from their own gravity equilibrium. The tip error is
    given in mm and in % of the FEM tip displacement from the undeformed tip; volumes as the
    largest relative error. A case the FEM cannot solve is recorded as such."""
    from softquad.plants.fem import FemArmPlant
    from softquad.plants.rom import single_arm_scene

    t0 = time.perf_counter()
    fem = FemArmPlant(single_arm_scene(plant.scene))
    a_g = plant.reduced_from_state(gravity_state)[0][:1]
    fem_g = fem.equilibrium(load_steps=2)
    rows = []
    for label, p in cases:
        try:
            s = fem_g if not np.any(p) else fem.equilibrium(p, initial=fem_g)
        except ConvergenceError as exc:
            rows.append({"case": label, "pressures_pa": p.tolist(), "fem_failed": str(exc)})
            continue
        tip_f = fem.tip_displacements(s)[0]
        vol_f = fem.cavity_volumes(s)[0]
        a = a_g if not np.any(p) else plant.equilibrium_reduced(p, np.repeat(a_g, plant.n_arms, axis=0))
        tip_r = plant.model.tip_displacements(a[0])[0]
        vol_r = plant.model.cavity_volumes(a[0])
        err = float(np.linalg.norm(tip_r - tip_f))
        row = {
            "case": label,
            "pressures_pa": p.tolist(),
            "fem_tip_m": tip_f.tolist(),
            "rom_tip_m": tip_r.tolist(),
            "tip_error_m": err,
            "tip_error_pct": 100.0 * err / max(float(np.linalg.norm(tip_f)), 1e-12),
        }
        row["volume_error_max_pct"] = float(100.0 * np.max(np.abs(np.asarray(vol_r) / vol_f - 1.0)))
        rows.append(row)
    ok = [r for r in rows if "tip_error_m" in r]
    worst = max(ok, key=lambda r: r["tip_error_pct"]) if ok else None
    summary = (
        "no case solved by the FEM"
        if worst is None
        else f"largest static tip error {worst['tip_error_m'] * 1e3:.3f} mm = "
        f"{worst['tip_error_pct']:.2f} % of the FEM tip displacement ({worst['case']})"
        + f"; largest volume error {max(r['volume_error_max_pct'] for r in ok):.2f} %"
    )
    return {"cases": rows, "summary": summary, "wall_s": time.perf_counter() - t0}
