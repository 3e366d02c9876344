"""The discretisation table with stored rows (experiments.convergence_stored): a finer level
too large for a run is read from the arm's stored study only when the run's own row agrees
with the study's; and the packaged study is the current default arm's (re-solved here)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from softquad.experiments import convergence_stored as cs
from softquad.experiments.config import ExperimentConfig
from softquad.experiments.convergence import _solve


def _row(level, order, unknowns, sag, lat):
    return {
        "level": level,
        "order": order,
        "unknowns": unknowns,
        "gravity_tip_m": [0.0, 0.0, -sag],
        "lateral_tip_m": [0.0, lat, -sag],
        "wall_s": 1.0,
    }


STUDY = {
    "measured": "2026-01-01",
    "command": "the command",
    "cases": [
        _row("coarse", 1, 100, 2e-3, 10e-3),
        _row("medium", 1, 300, 3.3e-3, 13e-3),
        _row("coarse", 2, 700, 3.6e-3, 17e-3),
        _row("medium", 2, 2000, 3.7e-3, 17.5e-3),
    ],
}


@pytest.fixture
def solved(monkeypatch):
    """measure_convergence replaced by the study's rows (no FEM), recording what was asked."""
    asked = []
    rows = {(c["level"], c["order"]): copy.deepcopy(c) for c in STUDY["cases"]}

    def fake(config, cases, path, log=print):
        asked.extend(cases)
        return [copy.deepcopy(rows[c]) for c in cases]

    monkeypatch.setattr(cs, "measure_convergence", fake)
    return asked, rows


def test_agrees_is_tight_and_checks_the_unknowns():
    a = _row("coarse", 2, 700, 3.6e-3, 17e-3)
    assert cs.agrees(a, copy.deepcopy(a))
    b = copy.deepcopy(a)
    b["lateral_tip_m"][1] *= 1 + 1e-5  # a 1e-5 change: another arm, not solver noise
    assert not cs.agrees(a, b)
    c = copy.deepcopy(a)
    c["unknowns"] = 701
    assert not cs.agrees(a, c)


def test_the_too_large_finer_level_comes_from_the_study_and_is_marked(solved, tmp_path):
    asked, _ = solved
    cfg = ExperimentConfig(order=2)
    cases, note = cs.run_cases_with_stored(cfg, tmp_path / "c.json", log=lambda s: None, study=STUDY)
    assert asked == [("coarse", 2), ("coarse", 1)]  # medium tet10 is never solved
    assert [(c["level"], c["order"]) for c in cases] == [("coarse", 2), ("coarse", 1), ("medium", 2)]
    assert cases[2]["stored"] is True and not cases[0].get("stored")
    assert "medium tet10" in note and "2026-01-01" in note and "agrees" in note


def test_a_run_whose_own_row_differs_does_not_use_the_study(solved, tmp_path):
    _, rows = solved
    rows[("coarse", 2)]["lateral_tip_m"][1] = 18e-3  # the run's arm is not the study's
    cases, note = cs.run_cases_with_stored(
        ExperimentConfig(order=2), tmp_path / "c.json", log=lambda s: None, study=STUDY
    )
    assert [(c["level"], c["order"]) for c in cases] == [("coarse", 2), ("coarse", 1)]
    assert "differs" in note


def test_other_materials_do_not_use_the_study(solved, tmp_path):
    cases, note = cs.run_cases_with_stored(
        ExperimentConfig(order=2, materials="physical"), tmp_path / "c.json", log=lambda s: None, study=STUDY
    )
    assert len(cases) == 2 and "paper materials" in note


def test_tet4_runs_solve_every_case(solved, tmp_path):
    asked, _ = solved
    cases, note = cs.run_cases_with_stored(
        ExperimentConfig(), tmp_path / "c.json", log=lambda s: None, study=STUDY
    )
    assert asked == [("coarse", 1), ("coarse", 2), ("medium", 1)] and note == ""


def test_the_packaged_study_is_the_default_arms():
    """Re-solve the study's cheapest row (coarse tet4): it must agree to AGREEMENT; when the
    default arm changes, this fails and the study (docs/calibration.md's command) is re-run."""
    study = cs.stored_study()
    assert {"measured", "command", "cases"} <= set(study)
    row = next(c for c in study["cases"] if (c["level"], c["order"]) == ("coarse", 1))
    fresh = _solve(ExperimentConfig(), "coarse", 1)
    got = {
        "unknowns": fresh.unknowns,
        "gravity_tip_m": fresh.gravity_tip_m,
        "lateral_tip_m": fresh.lateral_tip_m,
    }
    assert cs.agrees(got, row), (np.asarray(fresh.lateral_tip_m), np.asarray(row["lateral_tip_m"]))
    assert {(c["level"], c["order"]) for c in study["cases"]} >= cs.STORED_ONLY - {("paper", 2)}
