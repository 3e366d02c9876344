"""The PI experiment's controller-rate reference (issue 10, item 2; experiments.pi_reference).

compare_pi on synthetic pi.csv files with analytic answers (a constant tip offset, a linear
pressure offset, unequal time grids and ranges); the `--pi-reference Q` stage of `reproduce` on
the tiny arm end to end (the FEM and the ROM run); a run whose own scheme already is the FEM at
every control step (skipped, and bit-identical to a reference run of its configuration); bad
input. The tiny mesh is plumbing only (its numbers are no physics).
"""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import numpy as np
import pytest
from test_reduced_rom import tiny_rom_dir

from softquad.cli import _config, build_parser
from softquad.errors import SceneError
from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.config import ExperimentConfig
from softquad.experiments.pi_control import COLUMNS, run_pi_quadrant
from softquad.experiments.pi_reference import (
    compare_pi,
    comparison_section,
    reference_config,
    run_is_reference,
    run_scheme,
)
from softquad.experiments.reproduce import load_state, pi_params, reproduce
from softquad.paper import QUADRANT_TARGETS_M
from softquad.simulate.recorders import read_csv

P_MAX = 80e3
SAG = np.array([0.0, 0.0, -2e-3])  # the first row's tip (gravity), not part of the excursion
V = np.array([1e-4, 1.5e-3, 1.0e-3])  # reference tip velocity, m/s


def _write(path, t, tip, P, summary=None):
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for k, tk in enumerate(t):
            row = dict.fromkeys(COLUMNS, 0.0)
            row.update(time_s=tk, tip_dx_m=tip[k, 0], tip_dy_m=tip[k, 1], tip_dz_m=tip[k, 2])
            row.update({f"P{i + 1}_pa": P[k, i] for i in range(4)})
            w.writerow(row)
    if summary is not None:
        (path.parent / "summary.json").write_text(json.dumps(summary))
    return path


def _ref_tip(t):
    return SAG + np.outer(t, V)


def _ref_P(t):
    return np.column_stack([1e3 * t, 2e3 * t, 0.0 * t, 5e2 * t])


def _reference(tmp_path, t_end=10.0, dt=0.01, summary=None):
    t = np.arange(0.0, t_end + dt / 2, dt)
    return _write(tmp_path / "ref" / "pi.csv", t, _ref_tip(t), _ref_P(t), summary)


# ------------------------------------------------------------------ compare_pi, analytic
def test_constant_tip_offset(tmp_path):
    ref = _reference(tmp_path)
    t = np.arange(0.0, 10.0 + 1e-9, 1.0)  # the FEM every 1 s against a 10 ms reference
    c = np.array([3e-5, -4e-5, 0.0])  # |c| = 50 um
    run = _write(tmp_path / "run" / "pi.csv", t, _ref_tip(t) + c, _ref_P(t))
    r = compare_pi(run, ref, P_MAX)
    excursion = 10.0 * np.linalg.norm(V)  # from the first row, SAG excluded
    assert r.rows == 11 and (r.t_start_s, r.t_end_s) == (0.0, pytest.approx(10.0))
    assert r.tip_excursion_m == pytest.approx(excursion, rel=1e-12)
    assert r.tip_dev_max_m == pytest.approx(5e-5, rel=1e-9)
    assert r.tip_dev_rms_m == pytest.approx(5e-5, rel=1e-9)
    assert r.tip_dev_max_rel == pytest.approx(5e-5 / excursion, rel=1e-9)
    assert r.pressure_dev_max_pa == pytest.approx((0, 0, 0, 0), abs=1e-6)
    assert r.passed == (5e-5 / excursion <= 0.02)


def test_linear_pressure_ramp_offset(tmp_path):
    ref = _reference(tmp_path)
    t = np.arange(0.0, 10.0 + 1e-9, 0.5)
    k = np.array([10.0, -20.0, 0.0, 40.0])  # Pa/s: the offset grows to k * 10 s at the end
    run = _write(tmp_path / "run" / "pi.csv", t, _ref_tip(t), _ref_P(t) + np.outer(t, k))
    r = compare_pi(run, ref, P_MAX)
    assert r.pressure_dev_max_pa == pytest.approx(tuple(np.abs(k) * 10.0), rel=1e-9)
    assert r.pressure_dev_max_rel == pytest.approx(tuple(np.abs(k) * 10.0 / P_MAX), rel=1e-9)
    assert r.tip_dev_max_m == pytest.approx(0.0, abs=1e-15)


def test_unequal_time_grids_and_ranges(tmp_path):
    """Run rows between the reference's rows (interpolated: exact for the linear reference), the
    run stopping at 6.3 s (the common range ends there), and a deviation growing as e t."""
    ref = _reference(tmp_path, dt=0.1)
    t = np.arange(0.0, 6.3 + 1e-9, 0.35)  # 0.35 s: most rows fall between reference rows
    e = 2e-6  # m/s along z
    tip = _ref_tip(t) + np.outer(t, [0.0, 0.0, e])
    run = _write(tmp_path / "run" / "pi.csv", t, tip, _ref_P(t))
    r = compare_pi(run, ref, P_MAX)
    assert r.t_end_s == pytest.approx(6.3) and r.rows == len(t) == 19
    excursion = 6.3 * np.linalg.norm(V)  # the reference's excursion inside the common range
    assert r.tip_excursion_m == pytest.approx(excursion, rel=1e-9)
    assert r.tip_dev_max_m == pytest.approx(e * 6.3, rel=1e-9)
    assert r.time_of_tip_dev_max_s == pytest.approx(6.3)
    assert r.tip_dev_rms_m == pytest.approx(e * np.sqrt(np.mean(t**2)), rel=1e-9)
    assert r.tip_dev_rms_rel == pytest.approx(e * np.sqrt(np.mean(t**2)) / excursion, rel=1e-9)
    assert r.pressure_dev_max_pa == pytest.approx((0, 0, 0, 0), abs=1e-6)
    # The reference longer than the run, or the run longer than the reference: the same range.
    swapped = compare_pi(ref, run, P_MAX)
    assert (swapped.t_start_s, swapped.t_end_s) == (0.0, pytest.approx(6.3))


def test_the_two_percent_bar(tmp_path):
    ref = _reference(tmp_path)
    t = np.arange(0.0, 10.0 + 1e-9, 1.0)
    excursion = 10.0 * np.linalg.norm(V)
    for frac, passed in ((0.019, True), (0.021, False)):
        run = _write(tmp_path / f"run{frac}" / "pi.csv", t, _ref_tip(t) + [0, frac * excursion, 0], _ref_P(t))
        r = compare_pi(run, ref, P_MAX)
        assert r.tip_dev_max_rel == pytest.approx(frac, rel=1e-9)
        assert r.passed is passed and r.bar_rel == 0.02


def test_outcomes_come_from_the_summaries(tmp_path):
    ref = _reference(
        tmp_path,
        summary={
            "converged": True,
            "time_to_converge_s": 7.5,
            "final_time_s": 10.0,
            "final_error_norm_m": 0.0,
            "final_position_error_m": 4e-5,
        },
    )
    t = np.arange(0.0, 10.0 + 1e-9, 1.0)
    run = _write(tmp_path / "run" / "pi.csv", t, _ref_tip(t), _ref_P(t))
    given = {"converged": False, "time_to_converge_s": None, "final_time_s": 10.0, "final_error_norm_m": 1e-4}
    r = compare_pi(run, ref, P_MAX, run_summary=given)
    assert (r.ref_converged, r.ref_time_to_converge_s, r.ref_final_position_error_m) == (True, 7.5, 4e-5)
    assert (r.run_converged, r.run_final_error_norm_m, r.run_final_position_error_m) == (False, 1e-4, None)
    text = comparison_section(
        {"quadrant": "Q1", "scheme": "S", "reference_scheme": "R", "comparison": r.to_dict()}
    )
    assert "## PI at the controller's rate: error of this run's scheme" in text
    assert "| reached the deadband | no (stopped at 10.0 s) | yes, at 7.5 s |" in text
    assert "within the issue's 2 % bar" in text


# ------------------------------------------------------------------ compare_pi, bad input
def test_bad_input_is_refused_naming_the_fix(tmp_path):
    ref = _reference(tmp_path)
    t = np.arange(0.0, 2.0, 1.0)
    run = _write(tmp_path / "run" / "pi.csv", t, _ref_tip(t), _ref_P(t))
    with pytest.raises(SceneError, match="does not exist"):
        compare_pi(tmp_path / "nope.csv", ref, P_MAX)
    with pytest.raises(SceneError, match="positive Pmax"):
        compare_pi(run, ref, 0.0)
    with pytest.raises(SceneError, match="bar_rel"):
        compare_pi(run, ref, P_MAX, bar_rel=-1.0)
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,tip_dx_m\n0,0\n1,0\n")
    with pytest.raises(SceneError, match="lacks the columns"):
        compare_pi(bad, ref, P_MAX)
    late = _write(tmp_path / "late" / "pi.csv", t + 20.0, _ref_tip(t), _ref_P(t))
    with pytest.raises(SceneError, match="share no time range"):
        compare_pi(late, ref, P_MAX)
    still = _write(tmp_path / "still" / "pi.csv", t, np.tile(SAG, (2, 1)), _ref_P(t))
    with pytest.raises(SceneError, match="does not move"):
        compare_pi(run, still, P_MAX)
    one = _write(tmp_path / "one" / "pi.csv", t[:1], _ref_tip(t[:1]), _ref_P(t[:1]))
    with pytest.raises(SceneError, match="at least two rows"):
        compare_pi(one, ref, P_MAX)


# ------------------------------------------------------------------ config and CLI
def test_config_validates_pi_reference():
    with pytest.raises(SceneError, match=r"pi_reference = 'Q3'.*--pi-reference Q1.*--quadrants"):
        ExperimentConfig(quadrants=("Q1", "Q4"), pi_reference="Q3")
    with pytest.raises(SceneError, match="pi_reference = 'Q5'"):
        ExperimentConfig(pi_reference="Q5")
    assert ExperimentConfig(pi_reference="Q2").pi_reference == "Q2"


def test_cli_flag_reaches_the_config_and_config_json(tmp_path):
    args = build_parser().parse_args(["run", "pi", "--quadrants", "Q1,Q3", "--pi-reference", "Q3"])
    cfg = _config(args)
    assert cfg.pi_reference == "Q3"
    cfg.save(tmp_path / "config.json")
    assert ExperimentConfig.load(tmp_path / "config.json") == cfg
    assert _config(build_parser().parse_args(["reproduce"])).pi_reference is None


def test_reference_config_is_the_fem_at_every_control_step():
    cfg = ExperimentConfig(plant="rom", pi_fem_dt_s=1.0, quadrants=("Q1", "Q2"), pi_reference="Q2")
    dt = 0.0162  # 1 s / dt_c = 61.7: the FEM every 62 control steps
    r = reference_config(cfg, dt)
    assert (r.plant, r.rom, r.hold_factor, r.write_vtu, r.output_every) == ("fem", None, True, False, 1)
    assert r.quadrants == ("Q2",) and r.pi_fem_dt_s == dt and run_is_reference(r, dt)
    assert not run_is_reference(cfg, dt) and not run_is_reference(replace(cfg, plant="fem"), dt)
    assert run_is_reference(replace(cfg, plant="fem", pi_fem_dt_s=0.001), dt)
    assert "ROM" in run_scheme(cfg, dt)
    assert "every 1.004 s (62 control steps" in run_scheme(replace(cfg, plant="fem"), dt)


# ------------------------------------------------------------------ reproduce, end to end
#: 3e4 Pa per scene value (Pmax = 39 kPa, a control step of 33.3 ms), the FEM every 2 s against
#: the reference's 33.3 ms, 20 s of PI in Q1.
TINY = ExperimentConfig(
    level="tiny",
    pa_per_value=3e4,
    quadrants=("Q1",),
    pi_max_time_s=20.0,
    pi_fem_dt_s=2.0,
    write_vtu=False,
    convergence=False,
    pi_reference="Q1",
)


@pytest.fixture(scope="module")
def tiny_ref_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("piref") / "run"
    return out, reproduce(out, TINY, quiet=True, stages=("pi",))


def test_reference_stage_writes_its_folder_and_the_comparison(tiny_ref_run):
    out, results = tiny_ref_run
    rdir = out / "pi" / "Q1-reference"
    for name in ("pi.csv", "summary.json", "comparison.json"):
        assert (rdir / name).is_file(), name
    assert not (rdir / "vtu").exists()
    params, _ = pi_params(3e4)
    s = json.loads((rdir / "summary.json").read_text())
    assert s["fem_dt_s"] == s["control_dt_s"] == pytest.approx(params.dt_s)
    d = read_csv(rdir / "pi.csv")
    assert len(d["time_s"]) == s["fem_steps"] + 1 == int(np.ceil(20.0 / params.dt_s)) + 1  # a row per step
    assert np.all(d["factorizations"][1:] >= 0)
    saved = json.loads((rdir / "comparison.json").read_text())
    assert saved["comparison"] == json.loads((out / "results.json").read_text())["pi_reference"]["comparison"]
    # The comparison is compare_pi of the two folders (independently recomputed here).
    again = compare_pi(out / "pi" / "Q1" / "pi.csv", rdir / "pi.csv", params.p_max_pa)
    recomputed = json.loads(json.dumps(again.to_dict()))  # tuples as lists, like the file
    for key, value in recomputed.items():
        assert saved["comparison"][key] == (
            value if value is None or isinstance(value, bool) else pytest.approx(value)
        ), key
    assert saved["comparison"]["rows"] == 11  # the run's rows: t = 0, 2, ..., 20 s
    assert saved["comparison"]["tip_dev_max_m"] > 0  # two schemes, two trajectories
    assert "pi_reference_s" in results["timings"]
    assert "FEM every 2.000 s" in saved["scheme"]


def test_report_has_the_reference_section(tiny_ref_run):
    out, _ = tiny_ref_run
    text = (out / "report.md").read_text()
    assert "## PI at the controller's rate: error of this run's scheme" in text
    assert "`pi/Q1-reference/`" in text and "| max tip deviation |" in text
    assert "a row every 60 control steps, at its FEM steps" in text  # 2 s / 33.3 ms


def test_resume_does_not_rerun_the_reference(tiny_ref_run):
    out, _ = tiny_ref_run
    csv_path = out / "pi" / "Q1-reference" / "pi.csv"
    before = csv_path.stat().st_mtime_ns
    results = reproduce(out, resume=True, quiet=True, stages=("pi",))
    assert csv_path.stat().st_mtime_ns == before
    assert "pi_reference_s" not in results["timings"] and results["pi_reference"]["comparison"]["rows"] == 11


def test_a_run_at_the_controller_rate_is_its_own_reference(tmp_path):
    """pi_fem_dt_s at or below the control step: the run is the FEM at every control step. The
    stage is skipped (said so in the report, deviation 0), and a reference run of its
    configuration (what the stage would run) retraces it exactly."""
    cfg = replace(TINY, pi_fem_dt_s=0.001, hold_factor=True, pi_max_time_s=4.0)
    out = tmp_path / "run"
    results = reproduce(out, cfg, quiet=True, stages=("pi",))
    assert not (out / "pi" / "Q1-reference").exists()
    info = results["pi_reference"]
    assert info["run_is_reference"] and info["comparison"]["tip_dev_max_m"] == 0.0
    assert "This run's PI scheme is already the reference" in (out / "report.md").read_text()
    params, _ = pi_params(3e4)
    rcfg = reference_config(cfg, params.dt_s)
    plant = build_arm_plant(rcfg)
    run_pi_quadrant(
        plant,
        rcfg,
        params,
        "Q1",
        QUADRANT_TARGETS_M["Q1"],
        tmp_path / "ref",
        load_state(out / "gravity_state.npz"),
        show_progress=False,
    )
    r = compare_pi(out / "pi" / "Q1" / "pi.csv", tmp_path / "ref" / "pi.csv", params.p_max_pa)
    assert r.rows == int(np.ceil(4.0 / params.dt_s)) + 1
    assert r.tip_dev_max_m == 0.0 and r.pressure_dev_max_pa == (0.0, 0.0, 0.0, 0.0)


def test_rom_run_gets_a_fem_reference_with_its_own_gravity(tmp_path, request):
    cfg = replace(TINY, plant="rom", rom=tiny_rom_dir(request.config), rom_check=False, pi_max_time_s=6.0)
    out = tmp_path / "run"
    results = reproduce(out, cfg, quiet=True, stages=("pi",))
    rdir = out / "pi" / "Q1-reference"
    fem_g = load_state(rdir / "gravity_state.npz")  # the FEM's own equilibrium, not the ROM's
    rom_g = load_state(out / "gravity_state.npz")
    assert not np.array_equal(fem_g.positions, rom_g.positions)
    c = results["pi_reference"]["comparison"]
    params, _ = pi_params(3e4)
    assert c["rows"] == int(np.ceil(6.0 / params.dt_s)) + 1  # the ROM's rows: every control step
    assert "ROM" in results["pi_reference"]["scheme"]
    assert json.loads((rdir / "summary.json").read_text())["fem_dt_s"] == pytest.approx(params.dt_s)


def test_run_estimate_counts_the_reference_steps():
    """The size check before a run counts the reference's steps: one per control step."""
    from softquad.experiments.reproduce import run_estimate

    cfg = replace(TINY, pi_reference=None)
    plant = build_arm_plant(cfg)
    base, with_ref = run_estimate(cfg, plant, ("pi",)), run_estimate(TINY, plant, ("pi",))
    n_ref = int(np.ceil(20.0 / pi_params(3e4)[0].dt_s))  # 600 control steps of 33.3 ms
    assert with_ref.n_steps - base.n_steps == n_ref == 600 and with_ref.csv_rows - base.csv_rows == 601
    assert with_ref.vtu_files == base.vtu_files


def test_cli_refuses_a_reference_outside_the_quadrants(tmp_path, capsys):
    from softquad.cli import main

    argv = ["run", "pi", "--level", "tiny", "--quadrants", "Q1", "--pi-reference", "Q2"]
    assert main([*argv, "--out", str(tmp_path / "run"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "pi_reference = 'Q2'" in err and "--pi-reference Q1" in err
    assert not (tmp_path / "run").exists()
