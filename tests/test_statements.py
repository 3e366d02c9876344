"""The paper's statements as metrics (softquad.experiments.statements).

The match measures are pure functions of the peak pressures, so their values are asserted
exactly from their definitions. The end-to-end run uses the tiny mesh on a long, soft arm (the
default arm meshed that coarsely is too stiff to reach 5 cm): plumbing, plus the laws a run
must obey whatever the mesh: the fitted scale reproduces |dY| = 5 cm when the arm is solved
again at that pressure, the screen's pressure puts the tip at y = 1.5 cm, the peak pressures
are those of the quadrant's own time series, and a rerun reuses the written stages.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from softquad.arm.geometry import ArmGeometry
from softquad.errors import SceneError
from softquad.experiments import statements as st
from softquad.paper import PAPER_MAX_DY_M, QUADRANT_TARGETS_M

SCALE = 5.0e4  # Pa per scene value, for the synthetic summaries


def _pi_summary(peaks_values, converged=True, error=(0.0, 0.0, 0.0)):
    return {
        "max_pressures_pa": tuple(v * SCALE for v in peaks_values),
        "final_error_vector_m": error,
        "time_to_converge_s": 12.0 if converged else None,
        "converged": converged,
        "stopped_unreachable": not converged,
        "final_time_s": 13.0,
        "final_error_norm_m": 0.0 if converged else 1e-3,
        "final_position_error_m": float(np.linalg.norm(error)),
    }


def _calibration(dx_m):
    return {
        "pa_per_value": SCALE,
        "dy_m": PAPER_MAX_DY_M,
        "tip_displacement_m": [dx_m, PAPER_MAX_DY_M, -0.002],
        "gravity_tip_displacement_m": [0.0, 0.0, -0.003],
    }


def test_upper_measures_follow_their_definition():
    exact = st.upper_quadrant_measures([0.0, 0.0, 0.0, 0.8])
    assert exact["peak_mismatch"] == 0.0 and exact["others_mismatch"] == 0.0
    m = st.upper_quadrant_measures([0.1, 0.0, 0.0, 0.6])
    assert m["peak_value"] == 0.6 and m["others_value"] == 0.1
    assert m["peak_mismatch"] == pytest.approx(0.2 / 0.8)
    assert m["others_mismatch"] == pytest.approx(0.1 / 0.8)
    # Which cavity carries it does not matter (the labels are judged by the quadrant).
    assert st.upper_quadrant_measures([0.6, 0.0, 0.1, 0.0]) == m


def test_lower_measures_follow_their_definition():
    exact = st.lower_quadrant_measures([0.0, 0.2, 0.0, 0.2])
    assert exact["net_mismatch"] == pytest.approx(0.0) and exact["share_mismatch"] == 0.0
    assert exact["top2_sum_value"] == pytest.approx(0.4)
    m = st.lower_quadrant_measures([0.05, 0.3, 0.0, 0.1])
    assert m["top2_mean_value"] == pytest.approx(0.2) and m["net_mismatch"] == pytest.approx(0.0)
    assert m["share_ratio"] == pytest.approx(1 / 3) and m["share_mismatch"] == pytest.approx(2 / 3)
    assert m["third_value"] == 0.05
    alone = st.lower_quadrant_measures([0.0, 0.4, 0.0, 0.0])
    assert alone["share_ratio"] == 0.0 and alone["net_mismatch"] == pytest.approx(0.0)
    assert st.lower_quadrant_measures([0.0] * 4)["share_ratio"] == 0.0


def test_measures_refuse_bad_peaks():
    with pytest.raises(ValueError, match="finite values >= 0"):
        st.upper_quadrant_measures([0.0, -0.1, 0.0, 0.8])
    with pytest.raises(ValueError):
        st.lower_quadrant_measures([0.0, math.nan, 0.0, 0.2])


def test_screen_metrics_follow_their_definition():
    scale = 6.0e4
    patterns = {
        "upper": {"p_pa": 0.8 * scale, "tip_m": [-0.001, 0.015, 0.010]},
        "lower": {"p_pa": 0.3 * scale, "tip_m": [-0.001, 0.015, -0.012]},
    }
    out = st.screen_metrics(patterns, scale)
    assert out["qs.upper.mismatch"] == pytest.approx(0.0) and out["qs.upper.z_error_m"] == pytest.approx(0.0)
    assert out["qs.upper.x_error_m"] == pytest.approx(0.001)
    assert out["qs.lower.p_value"] == pytest.approx(0.3) and out["qs.lower.mismatch"] == pytest.approx(0.5)
    assert out["qs.lower.z_error_m"] == pytest.approx(0.002)
    assert all(math.isnan(out[f"qs.single_lower.{k}"]) for k in ("p_value", "z_error_m"))  # not screened
    assert set(out) <= set(st.METRICS)


def test_statement_metrics_of_a_paper_exact_arm():
    """Synthetic summaries that are exactly the paper: every mismatch 0, every statement met."""
    pi = {
        "Q1": _pi_summary([0.0, 0.0, 0.0, 0.8]),
        "Q2": _pi_summary([0.0, 0.0, 0.8, 0.0]),
        "Q3": _pi_summary([0.0, 0.2, 0.0, 0.2]),
        "Q4": _pi_summary([0.2, 0.0, 0.2, 0.0]),
    }
    out = st.statement_metrics(_calibration(-0.018), pi)
    assert tuple(out) == st.METRICS[: len(out)] and set(out) <= set(st.METRICS)
    assert out["dx.mismatch"] == pytest.approx(0.0, abs=1e-12)
    assert out["objective"] == pytest.approx(0.0, abs=1e-12)
    assert out["statements_met"] == out["statements_judged"] == 6.0
    assert out["Q1.dominant_cavity"] == 4.0 and out["Q2.dominant_cavity"] == 3.0
    assert out["Q1.peak_P4_value"] == pytest.approx(0.8)
    assert out["gravity.tip_sag_m"] == pytest.approx(0.003)
    assert out["calibration.peak_pressure_pa"] == pytest.approx(1.3 * SCALE)


def test_statement_metrics_group_worst_case_and_missing_quadrants():
    pi = {
        "Q1": _pi_summary([0.0, 0.0, 0.0, 1.2], converged=False, error=(0.001, 0.0, 0.002)),
        "Q3": _pi_summary([0.0, 0.5, 0.0, 0.1]),
    }
    out = st.statement_metrics(_calibration(-0.009), pi)
    assert out["dx.mismatch"] == pytest.approx(0.5)
    assert out["upper.peak_mismatch"] == pytest.approx(0.5)
    assert out["lower.net_mismatch"] == pytest.approx(0.5)
    assert out["lower.share_ratio"] == pytest.approx(0.2)
    assert all(math.isnan(out[f"Q2.{k}"]) for k in ("converged", "peak_P1_value", "final_ex_m"))
    assert out["all.quadrants_run"] == 2.0 and out["all.converged_count"] == 1.0
    assert out["all.max_final_position_error_m"] == pytest.approx(math.hypot(0.001, 0.002))
    # dx (no), upper peak (no), others (yes), lower net (no), share (no), convergence (no)
    assert out["statements_met"] == 1.0 and out["statements_judged"] == 6.0
    assert out["objective"] == pytest.approx(0.5 + 0.5 + 0.0 + 0.5 + 0.8)
    # a group taken over two quadrants keeps the worst mismatch and the mean value
    both = st.statement_metrics(
        _calibration(-0.018), {"Q1": _pi_summary([0, 0, 0, 0.8]), "Q2": _pi_summary([0, 0, 0.4, 0])}
    )
    assert both["upper.peak_mismatch"] == pytest.approx(0.5)
    assert both["upper.peak_value"] == pytest.approx(0.6)
    assert math.isnan(both["lower.net_mismatch"])


def test_config_from_params():
    cfg = st.config_from_params({})
    assert cfg.geometry == ArmGeometry() and cfg.quadrants == ("Q1", "Q3")
    cfg = st.config_from_params({"geometry.spine_height": 0.008, "quadrants": "Q2, Q4", "order": 2})
    assert cfg.geometry.spine_height == 0.008 and cfg.quadrants == ("Q2", "Q4") and cfg.order == 2
    assert st.config_from_params({"quadrants": ""}).quadrants == ()
    assert not st.config_from_params({"screen": False}).screen
    short = st.config_from_params({"arm_length": 0.1}).geometry  # keeps the 12 mm end cap
    assert short.length == 0.1 and short.cavity_end == pytest.approx(0.088)
    for bad, match in (
        ({"geometry.spine_hieght": 0.01}, "unknown key"),
        ({"solver": "x"}, "unknown key"),
        ({"quadrants": "Q5"}, "quadrants"),
        ({"pi_fem_dt_s": 0.0}, "positive"),
        ({"order": 3}, "order"),
        ({"pi_loop": "fast"}, "pi_loop"),
        ({"preset": "nope"}, "preset"),
    ):
        with pytest.raises(SceneError, match=match):
            st.config_from_params(bad)


LONG_SOFT_ARM = {
    "level": "tiny",
    "geometry.length": 0.2,
    "geometry.cavity_end": 0.188,
    "geometry.spine_thickness": 0.0015,
    "quadrants": "Q1",
    "pi_max_time_s": 3.0,
}


@pytest.fixture(scope="module")
def tiny_point(tmp_path_factory):
    workdir = tmp_path_factory.mktemp("statements")
    return workdir, st.paper_statements(dict(LONG_SOFT_ARM), workdir)


def test_tiny_run_structure(tiny_point):
    workdir, out = tiny_point
    assert set(st.METRICS) <= set(out)
    assert st.paper_statements.metrics == st.METRICS
    assert out["all.quadrants_run"] == 1.0 and math.isnan(out["Q3.converged"])
    assert out["Q1.converged"] in (0.0, 1.0)
    saved = json.loads((workdir / "statements.json").read_text())
    assert saved["objective"] == pytest.approx(out["objective"])


def test_tiny_run_obeys_its_laws(tiny_point):
    from softquad.arm.scene import build_arm_scene
    from softquad.experiments.calibration import left_pressures
    from softquad.plants.fem import FemArmPlant
    from softquad.simulate.recorders import read_csv

    workdir, out = tiny_point
    cfg = st.config_from_params(LONG_SOFT_ARM)
    plant = FemArmPlant(build_arm_scene(cfg.geometry, "tiny"))
    gravity = plant.equilibrium(load_steps=2)
    # the fitted scale reproduces 5 cm: the arm solved again at 1.3 values in the left pair
    fitted = plant.equilibrium(left_pressures(1.3 * out["calibration.pa_per_value"]), initial=gravity)
    tip = plant.tip_displacements(fitted)[0]
    assert abs(tip[1]) == pytest.approx(PAPER_MAX_DY_M, rel=2e-3)
    assert out["periodic.dx_m"] == pytest.approx(abs(tip[0]), rel=1e-2, abs=1e-6)
    # the screen's pressure (cavity 4 alone) puts the tip at the targets' y = 1.5 cm
    p = out["qs.upper.p_value"] * out["calibration.pa_per_value"]
    s = plant.equilibrium(np.array([0.0, 0.0, 0.0, p]), initial=gravity)
    assert plant.tip_displacements(s)[0][1] == pytest.approx(QUADRANT_TARGETS_M["Q1"][1], rel=2e-3)
    # the peaks (scene values, over every control step) bound the maxima of the quadrant's
    # series (recorded at FEM steps) from above, and stay within [Pmin, Pmax] = [0, 1.3]
    d = read_csv(workdir / "pi" / "Q1.csv")
    for i in range(1, 5):
        recorded = float(np.max(d[f"P{i}_pa"])) / out["calibration.pa_per_value"]
        # the series is written with 10 significant digits (statements.py, f"{v:.10g}"): a
        # recorded value may exceed the exact one by up to 5e-10 of itself through rounding
        assert recorded * (1.0 - 1e-9) - 1e-12 <= out[f"Q1.peak_P{i}_value"] <= 1.3 + 1e-12
    assert d["time_s"][-1] == pytest.approx(out["Q1.final_time_s"])
    assert d["tip_dz_m"][-1] == pytest.approx(QUADRANT_TARGETS_M["Q1"][2] - out["Q1.final_ez_m"])


def test_lean_pi_loop_is_run_pi_quadrant(tmp_path):
    """The lean loop runs the same law, plant and stop rules as experiments.pi_control: the
    same pressures and tip to rounding (its peaks are maxima over every control step, the
    reference's over the FEM steps it records, so they can only be larger, by < one step)."""
    from softquad.arm.scene import build_arm_scene
    from softquad.experiments.config import ExperimentConfig
    from softquad.experiments.pi_control import run_pi_quadrant
    from softquad.experiments.reproduce import pi_params
    from softquad.plants.fem import FemArmPlant

    cfg = st.config_from_params(LONG_SOFT_ARM)
    plant = FemArmPlant(build_arm_scene(cfg.geometry, "tiny"))
    gravity = plant.equilibrium(load_steps=2)
    params, _ = pi_params(1.0e5)
    target = QUADRANT_TARGETS_M["Q3"]
    exp = ExperimentConfig(level="tiny", pi_fem_dt_s=0.5, pi_max_time_s=4.0, write_vtu=False)
    ref = run_pi_quadrant(plant, exp, params, "Q3", target, tmp_path, gravity, show_progress=False).to_dict()
    lean = st.lean_pi_quadrant(plant, params, "Q3", target, gravity, 0.5, 4.0, 1.0, 20.0)
    assert lean["fem_steps"] == ref["fem_steps"] and lean["final_time_s"] == pytest.approx(
        ref["final_time_s"]
    )
    assert lean["converged"] == ref["converged"]
    np.testing.assert_allclose(lean["final_pressures_pa"], ref["final_pressures_pa"], rtol=1e-8, atol=1e-6)
    np.testing.assert_allclose(
        lean["final_error_vector_m"], ref["final_error_vector_m"], rtol=1e-7, atol=1e-12
    )
    assert lean["final_error_norm_m"] == pytest.approx(ref["final_error_norm_m"], rel=1e-7)
    assert max(lean["max_pressures_pa"]) > 0
    for a, b in zip(lean["max_pressures_pa"], ref["max_pressures_pa"], strict=True):
        assert b - 1e-6 <= a <= b + 0.05 * max(ref["max_pressures_pa"])


def test_rerun_reuses_the_stages(tiny_point):
    workdir, out = tiny_point
    stamp = (workdir / "pi" / "Q1.json").stat().st_mtime_ns
    again = st.paper_statements(dict(LONG_SOFT_ARM), workdir)
    assert (workdir / "pi" / "Q1.json").stat().st_mtime_ns == stamp
    assert all(again[k] == out[k] or (math.isnan(again[k]) and math.isnan(out[k])) for k in st.METRICS)


# ---------------------------------------------------------------------------- the study's tables
def test_study_tables_rank_and_bound_from_their_definitions(tmp_path):
    from softquad.experiments import calibration_study as cs

    # The linear bound: 1.3 values <-> 5 cm scaled to 1.5 cm.
    assert cs.linear_lower_value(0.015) == pytest.approx(1.3 * 0.3)
    path = tmp_path / "results.csv"
    path.write_text(
        "point,status,objective,statements_met,geometry.spine_height,error\n"
        "p0000,ok,6.0,2,0.010,\n"
        "p0001,failed,,,0.012,MeshError: x\n"
        "p0002,ok,5.0,1,0.006,\n"
        "p0003,ok,5.0,3,0.008,\n"
    )
    rows = cs.load_rows(path)
    assert math.isnan(rows[1]["objective"]) and rows[1]["error"] == "MeshError: x"
    assert [r["point"] for r in cs.rank_by_objective(rows)] == ["p0003", "p0002", "p0000"]
    md = cs.markdown_table(
        cs.ok_rows(rows), [("point", "point", 1, ""), ("geometry.spine_height", "h (mm)", 1e3, ".1f")]
    )
    assert md.splitlines()[2] == "| p0000 | 10.0 |" and len(md.splitlines()) == 5


def test_study_figure_is_written(tmp_path):
    from softquad.experiments import calibration_study as cs

    screen = [
        {
            "status": "ok",
            "geometry.spine_height": h,
            "arm_length": 0.11,
            "geometry.outer_wall": 0.002,
            "periodic.dx_m": 0.017,
            "qs.upper.p_value": 1.0,
            "qs.lower.p_value": 0.6,
            "qs.upper.z_error_m": 0.008,
        }
        for h in (0.006, 0.01)
    ]
    pi = [{"status": "ok", **{f"{q}.peak_P{i}_value": 0.1 * i for q in ("Q1", "Q3") for i in range(1, 5)}}]
    out = cs.study_figure(screen, pi, {"a": [(0.0, 0.0), (1.3, 0.05)]}, tmp_path / "f.png")
    assert out.stat().st_size > 10_000
