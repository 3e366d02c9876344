"""Scenarios and the runner (softquad.quad.scenario / schedule / runner), on short flights.

* Every named scenario loads; the pressure schedules give the paper's signal (eq. 2-3) and the
  asymmetric ramp at known times.
* run_scenario writes trajectory.csv with the documented columns, summary.json with the
  documented keys and the plots; a hover from the equilibrium has zero error.
* Bad arguments fail with SceneError naming the fix.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from softquad.errors import SceneError
from softquad.quad.runner import run_scenario, trajectory_columns
from softquad.quad.scenario import load_scenario, scenario_names

NAMES = ["asymmetric-morph", "hover", "hover-morphing", "step", "yaw"]
SUMMARY_KEYS = {
    "rms_position_error_m",
    "max_position_error_m",
    "rms_attitude_error_deg",
    "peak_thrust_n",
    "motor_saturated",
}


def test_the_five_scenarios_exist_and_load():
    assert scenario_names() == NAMES
    for name in NAMES:
        s = load_scenario(name)
        assert s.name == name and s.duration_s > 0


def test_periodic_schedule_is_the_papers_signal():
    s = load_scenario("hover-morphing").pressure
    quarter = 1.0 / (4 * 0.05)  # sin = 1: P_L = P0 + A, P_R = P0 - A
    p = s(quarter)
    np.testing.assert_allclose(p, np.tile([0.0, 1.3e5, 0.0, 1.3e5], (4, 1)), atol=1e-6)
    np.testing.assert_allclose(s(0.0), 6.5e4)


def test_asymmetric_schedule_ramps_two_arms():
    s = load_scenario("asymmetric-morph").pressure
    np.testing.assert_allclose(s(0.5), 0.0)
    mid = s(2.0)  # half-way up the 1 s -> 3 s ramp
    np.testing.assert_allclose(mid[:2], np.tile([0.0, 6.5e4, 0.0, 6.5e4], (2, 1)))
    np.testing.assert_allclose(mid[2:], 0.0)
    np.testing.assert_allclose(s(5.0)[0], [0.0, 1.3e5, 0.0, 1.3e5])


def test_run_scenario_writes_the_run_folder(tmp_path):
    summary = run_scenario("hover-morphing", tmp_path / "run", duration=0.1)
    out = tmp_path / "run"
    assert {p.name for p in out.iterdir()} >= {
        "trajectory.csv",
        "summary.json",
        "path3d.png",
        "errors.png",
        "thrusts.png",
        "tip_deflections.png",
    }
    on_disk = json.loads((out / "summary.json").read_text())
    assert set(on_disk) >= SUMMARY_KEYS and on_disk["mixer"] == "morphing" and on_disk["n_steps"] == 50
    with open(out / "trajectory.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == trajectory_columns()
    assert rows[0][:15] == [
        "time_s",
        "x_m",
        "y_m",
        "z_m",
        "qw",
        "qx",
        "qy",
        "qz",
        "p_rad_s",
        "q_rad_s",
        "r_rad_s",
        "thrust1_n",
        "thrust2_n",
        "thrust3_n",
        "thrust4_n",
    ]
    assert len(rows) == 52  # header + t = 0 .. 0.1 s at 500 Hz
    table = np.array(rows[1:], dtype=float)
    np.testing.assert_allclose(table[:, 0], np.arange(51) * 0.002, atol=1e-12)
    # the scheduled pressures are recorded (rigid arms ignore them): P1 of arm 1 at t = 0.1 s
    col = rows[0].index("arm1_p1_pa")
    assert table[-1, col] == pytest.approx(6.5e4 - 6.5e4 * np.sin(2 * np.pi * 0.05 * 0.1))
    # a hover started at equilibrium stays there
    assert summary["max_position_error_m"] < 1e-12 and summary["motor_saturated"] is False
    assert summary["peak_thrust_n"] == pytest.approx(9.81 * summary["vehicle_mass_kg"] / 4, rel=1e-9)


def test_fixed_mixer_and_no_plots(tmp_path):
    summary = run_scenario("step", tmp_path, mixer="fixed", duration=0.05, plots=False)
    assert summary["mixer"] == "fixed" and "plots" not in summary
    assert not (tmp_path / "errors.png").exists()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mixer": "adaptive"}, "morphing"),
        ({"arms": "rom", "arm_rate_hz": 300.0}, "divide"),
        ({"arms": "springs"}, "rigid"),
        ({"duration": -1.0}, "duration"),
    ],
)
def test_bad_arguments(tmp_path, kwargs, match):
    with pytest.raises(SceneError, match=match):
        run_scenario("hover", tmp_path, **kwargs)


def test_unknown_scenario_lists_the_names():
    with pytest.raises(SceneError, match="hover-morphing"):
        load_scenario("loop-the-loop")


def test_compare_figure_of_two_runs(tmp_path):
    from softquad.quad.compare import main, read_trajectory

    for mixer in ("fixed", "morphing"):
        run_scenario("hover", tmp_path / mixer, mixer=mixer, duration=0.02, plots=False)
    t = read_trajectory(tmp_path / "fixed")
    assert list(t) == trajectory_columns() and len(t["time_s"]) == 11
    out = tmp_path / "cmp.png"
    assert main([str(tmp_path / "fixed"), str(tmp_path / "morphing"), "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    with pytest.raises(SceneError, match="run folder"):
        read_trajectory(tmp_path / "nowhere")
