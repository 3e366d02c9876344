"""The report's discretisation table when the next finer level is too expensive to solve in
a run: read from the arm's stored study, and trusted only when the run's own row agrees.

A reproduction on quadratic tets would need medium tet10 (64,932 unknowns; a static solve of
22 minutes on this project's 2-core machine) to judge its mesh. That case was measured once
for the default arm (data/arm_convergence.json, with its command); a run solves its own
(level, order) and the other order at its level as before, and takes a STORED_ONLY case from
the study instead of solving it. The stored case is used only when the study is for the
run's arm: the run's freshly solved (level, order) row must equal the study's row for the same
case (same unknowns; tips within AGREEMENT relative, a far looser bar than solver noise and
far tighter than any change of geometry or material). Otherwise the finer case is left out and
the report says why. Every stored row is marked "stored" in convergence.json and the report.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from importlib import resources
from pathlib import Path

import numpy as np

from softquad.experiments.config import ExperimentConfig
from softquad.experiments.convergence import convergence_cases
from softquad.experiments.convergence_table import measure_convergence

__all__ = ["AGREEMENT", "STORED_ONLY", "agrees", "run_cases_with_stored", "stored_study"]

#: Cases a run reads from the stored study rather than solving: (level, order).
STORED_ONLY: frozenset[tuple[str, int]] = frozenset({("medium", 2), ("paper", 2)})
#: Relative tip agreement that identifies the run's arm with the study's.
AGREEMENT = 1e-6


def stored_study() -> dict:
    """The packaged study: {"what", "measured", "command", "cases": [...]}."""
    text = resources.files("softquad.experiments").joinpath("data/arm_convergence.json").read_text()
    return json.loads(text)


def agrees(a: dict, b: dict, tol: float = AGREEMENT) -> bool:
    """Same unknowns and gravity/lateral tips within `tol` relative."""
    if int(a["unknowns"]) != int(b["unknowns"]):
        return False
    for key in ("gravity_tip_m", "lateral_tip_m"):
        ta, tb = np.asarray(a[key], float), np.asarray(b[key], float)
        if not np.linalg.norm(ta - tb) <= tol * np.linalg.norm(tb):
            return False
    return True


def run_cases_with_stored(
    config: ExperimentConfig,
    path: Path | str,
    log: Callable[[str], None] = print,
    study: dict | None = None,
) -> tuple[list[dict], str]:
    """The run's convergence cases (convergence.convergence_cases): the solvable ones solved
    (resumable through `path`, as measure_convergence), the STORED_ONLY ones from the study
    when the run's own row agrees with it. Returns (cases, note): the note says which rows
    are stored and from where, or why a stored row was not used ("" when none is involved)."""
    wanted = convergence_cases(config)
    solve = [c for c in wanted if c not in STORED_ONLY]
    cases = measure_convergence(config, solve, path, log=log)
    stored_keys = [c for c in wanted if c in STORED_ONLY]
    if not stored_keys:
        return cases, ""
    study = stored_study() if study is None else study
    by_key = {(c["level"], int(c["order"])): c for c in study["cases"]}
    own = cases[0]  # the run's (level, order): convergence_cases puts it first
    ref = by_key.get((own["level"], int(own["order"])))
    label = ", ".join(f"{lv} tet{4 if o == 1 else 10}" for lv, o in stored_keys)
    if (
        config.materials != "paper"
        or config.conforming
        or ref is None
        or not agrees(own, ref)
        or any(k not in by_key for k in stored_keys)
    ):
        why = (
            "the study is for the paper materials and the tie-coupled arm"
            if config.materials != "paper" or config.conforming
            else "the run's own row differs from the study's"
            if ref is not None
            else "the study has no row for the run's discretisation"
        )
        return cases, (
            f"{label}: not solved in a run (too large) and not taken from the stored study: {why}."
        )
    for k in stored_keys:
        cases.append({**by_key[k], "stored": True})
    return cases, (
        f"{label}: from the stored study of this arm ({study['measured']}; {study['command']}), "
        f"not solved in this run; the run's own {own['level']} tet{4 if own['order'] == 1 else 10} "
        f"row agrees with the study's to {AGREEMENT:g} relative, so the study is for this arm."
    )
