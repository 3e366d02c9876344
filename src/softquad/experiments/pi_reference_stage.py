"""reproduce's PI reference stage: one quadrant again with the full FEM at every control step,
and the run's error against it (the comparison itself: softquad.experiments.pi_reference)."""

from __future__ import annotations

import time
from pathlib import Path

from softquad.control.pi import PIParams
from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.config import ExperimentConfig
from softquad.experiments.pi_control import run_pi_quadrant
from softquad.experiments.pi_reference import (
    compare_pi,
    reference_config,
    reference_scheme,
    rows_note,
    run_is_reference,
    run_scheme,
)
from softquad.experiments.state_io import load_state, save_state
from softquad.files import write_json
from softquad.model.state import State
from softquad.paper import QUADRANT_TARGETS_M

__all__ = ["pi_reference_stage"]


def _log(msg: str, quiet: bool) -> None:
    if not quiet:
        print(msg, flush=True)


def pi_reference_stage(
    out: Path,
    config: ExperimentConfig,
    plant,
    params: PIParams,
    gstate: State,
    pis: dict,
    resume,
    quiet,
    timings,
) -> dict:
    """Run config.pi_reference's quadrant with the full FEM at every control step into
    out/pi/<Q>-reference/ (skipped when its summary.json exists, or when the run's own scheme is
    that already), and compare the run's quadrant with it (softquad.experiments.pi_reference)."""
    q = config.pi_reference
    assert q is not None
    run_dir = out / "pi" / q
    info: dict = {
        "quadrant": q,
        "scheme": run_scheme(config, params.dt_s),
        "reference_scheme": reference_scheme(params.dt_s),
        "rows_note": rows_note(config, params.dt_s),
    }
    if run_is_reference(config, params.dt_s):
        _log(f"PI reference {q}: this run's scheme is the FEM at every control step already; skipped", quiet)
        info["run_is_reference"] = True
        run_csv = run_dir / "pi.csv"
        info["comparison"] = compare_pi(run_csv, run_csv, params.p_max_pa).to_dict()
        return info
    rdir = out / "pi" / f"{q}-reference"
    spath = rdir / "summary.json"
    if not spath.exists():
        t = time.perf_counter()
        rcfg = reference_config(config, params.dt_s)
        if config.plant == "fem" and config.holds_factor:
            rplant, rgrav = plant, gstate  # the run's FEM plant is the reference's already
        else:
            rplant = build_arm_plant(rcfg, show_progress=not quiet)
            if config.plant == "fem":
                rgrav = gstate  # the same FEM: the same gravity equilibrium
            else:  # the ROM's gravity state is the ROM's own: the FEM needs its own
                g_path = rdir / "gravity_state.npz"
                if g_path.exists():
                    rgrav = load_state(g_path)
                else:
                    rdir.mkdir(parents=True, exist_ok=True)
                    rgrav = rplant.equilibrium(load_steps=2)
                    save_state(g_path, rgrav)
        _log(f"PI reference {q}: {info['reference_scheme']} ...", quiet)
        s = run_pi_quadrant(
            rplant,
            rcfg,
            params,
            q,
            QUADRANT_TARGETS_M[q],
            rdir,
            rgrav,
            resume=resume,
            show_progress=not quiet,
        )
        write_json(spath, s.to_dict())
        timings["pi_reference_s"] = time.perf_counter() - t
    cmp = compare_pi(run_dir / "pi.csv", rdir / "pi.csv", params.p_max_pa, run_summary=pis[q])
    write_json(rdir / "comparison.json", {**info, "comparison": cmp.to_dict()})
    info["comparison"] = cmp.to_dict()
    _log(
        f"PI reference {q}: max tip deviation {cmp.tip_dev_max_m * 1e3:.3g} mm = "
        f"{cmp.tip_dev_max_rel * 100:.3g} % of the reference's excursion "
        f"({'within' if cmp.passed else 'outside'} the 2 % bar)",
        quiet,
    )
    return info
