"""The paper's experiments end to end: `reproduce`, its output folder, resume, the CLI, the
pressure-scale calibration and ExperimentConfig.

Runs use the "tiny" arm mesh (elements larger than the walls: plumbing only, no physics numbers)
and short settings; the calibration check uses "coarse".
"""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import numpy as np
import pytest

from softquad.cli import main
from softquad.errors import SceneError
from softquad.experiments import periodic as periodic_mod
from softquad.experiments import pi_control
from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.calibration import calibrate_pressure_scale, left_pressures
from softquad.experiments.config import ExperimentConfig
from softquad.experiments.reproduce import reproduce
from softquad.plants.fem import FemArmPlant
from softquad.simulate.recorders import read_csv
from softquad.viz.vtk_export import read_pvd

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"

#: Short settings: 0.25 period of the 0.05 Hz signal = 5 s in 10 steps (ends at the peak of
#: P_left); 40 FEM steps of PI per quadrant. 3e4 Pa per scene value keeps the tiny mesh stable
#: (Pmax = 1.3 values = 39 kPa).
TINY = ExperimentConfig(
    level="tiny",
    periodic_periods=0.25,
    periodic_dt_s=0.5,
    quadrants=("Q1", "Q4"),
    pi_max_time_s=20.0,
    pi_fem_dt_s=0.5,
    pa_per_value=3e4,
    vtu_every_s=1.0,
)


def _assert_png(path):
    assert path.is_file(), path
    data = path.read_bytes()
    assert len(data) > 1000 and data[:8] == PNG_SIGNATURE, path


def _assert_pvd_ok(pvd_path):
    entries = read_pvd(pvd_path)
    assert entries, pvd_path
    times = np.array([t for t, _ in entries])
    assert np.all(np.diff(times) > 0), times
    for _, name in entries:
        f = pvd_path.parent / name
        assert f.is_file() and f.stat().st_size > 0, f
    return times


# ------------------------------------------------------------------------ 1. end to end
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "run"
    results = reproduce(out, TINY, quiet=True)
    return out, results


def test_reproduce_writes_the_run_folder(tiny_run):
    out, results = tiny_run
    for name in ("config.json", "results.json", "report.md", "gravity_state.npz"):
        assert (out / name).is_file(), name
    assert ExperimentConfig.load(out / "config.json") == TINY
    saved = json.loads((out / "results.json").read_text())
    assert saved["pa_per_value"] == pytest.approx(3e4)
    assert saved["calibration"] is None
    assert set(saved["pi"]) == {"Q1", "Q4"}
    assert saved["periodic"]["steps"] == 10
    assert saved["periodic"]["duration_s"] == pytest.approx(5.0)
    for name in ("periodic_tip_displacement", "pi_error", "pi_pressures"):
        _assert_png(out / "figures" / f"{name}.png")


def test_report_has_paper_vs_softquad_table(tiny_run):
    out, _ = tiny_run
    report = (out / "report.md").read_text()
    assert "| quantity | paper | softquad |" in report
    assert "max tip \\|dY\\|" in report
    for q in TINY.quadrants:
        assert f"| PI {q}:" in report, q
    assert "| PI Q2:" not in report  # only the quadrants that were run


def test_periodic_csv_and_vtu_series(tiny_run):
    out, _ = tiny_run
    path = out / "periodic" / "periodic.csv"
    with path.open(newline="") as f:
        header = next(csv.reader(f))
    assert header == periodic_mod.COLUMNS
    assert header[:5] == ["time_s", "P1_pa", "P2_pa", "P3_pa", "P4_pa"]
    d = read_csv(path)
    np.testing.assert_allclose(d["time_s"], np.arange(11) * 0.5)
    # Eq. 2-3: P_left = P0 + A sin in 2 and 4, P_right = P0 - A sin in 1 and 3; P0 = A = 0.65
    # values = 19.5 kPa; 5 s is the quarter period, where P_left = 1.3 values and P_right = 0.
    np.testing.assert_allclose(d["P2_pa"], d["P4_pa"])
    np.testing.assert_allclose(d["P1_pa"], d["P3_pa"])
    np.testing.assert_allclose(d["P1_pa"] + d["P2_pa"], 2 * 0.65 * 3e4)
    assert d["P2_pa"][-1] == pytest.approx(1.3 * 3e4) and abs(d["P1_pa"][-1]) < 1e-6
    # Left pair up -> tip toward +y, growing.
    assert d["tip_dy_m"][-1] > d["tip_dy_m"][0] and d["tip_dy_m"][-1] > 0
    assert np.all(d["V2_m3"] > 0) and np.all(d["arms_max_deviation_m"] == 0)
    # Factorisations per step: whole numbers, and the run's first solve cannot reuse a factor.
    f = d["factorizations"]
    assert np.all(f >= 0) and np.all(f == np.round(f)) and f[1:].sum() >= 1
    times = _assert_pvd_ok(out / "periodic" / "vtu" / "periodic.pvd")
    np.testing.assert_allclose(times, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0])


def test_pi_error_decreases_in_each_quadrant(tiny_run):
    out, results = tiny_run
    for q in TINY.quadrants:
        path = out / "pi" / q / "pi.csv"
        assert path.is_file()
        d = read_csv(path)
        with path.open(newline="") as f:
            assert next(csv.reader(f)) == pi_control.COLUMNS
        t = d["time_s"]
        assert np.all(np.diff(t) > 0)
        e = d["error_norm_m"][1:]  # row 0 is the initial state, before the first control step
        assert np.isnan(d["error_norm_m"][0]) and np.all(np.isfinite(e))
        assert e[-1] < e[0], q
        slope = np.polyfit(t[1:], e, 1)[0]
        assert slope < 0, q
        assert np.mean(np.diff(e) <= 0) >= 0.9, q  # decreasing at (nearly) every FEM step
        summ = results["pi"][q]
        assert summ["final_time_s"] == pytest.approx(t[-1])
        assert summ["final_error_norm_m"] == pytest.approx(e[-1])
        _assert_pvd_ok(out / "pi" / q / "vtu" / "pi.pvd")


# ------------------------------------------------------------------------ 2. calibration
def test_calibration_on_coarse_reaches_target():
    asim = build_arm_plant(ExperimentConfig(level="coarse"))
    g = asim.equilibrium(np.zeros(4), load_steps=2)
    target = 0.01
    cal = calibrate_pressure_scale(asim, g, target)
    assert abs(cal.dy_m - target) <= 1e-3 * target
    assert cal.pa_per_value > 0
    assert cal.equivalent_sofa_dt_s == pytest.approx(1e3 / cal.pa_per_value)
    # The curve is monotone in pressure and starts at the gravity state.
    p, dy = np.array(cal.curve).T
    assert p[0] == 0.0 and np.all(np.diff(dy) > 0)
    # Re-solving at the calibrated peak pressure from the gravity state reproduces it (up to the
    # Newton tolerance, not the calibration tolerance).
    s = asim.equilibrium(left_pressures(1.3 * cal.pa_per_value), initial=g)
    d = asim.tip_displacements(s)[0]
    assert abs(d[1]) == pytest.approx(cal.dy_m, rel=1e-5)
    np.testing.assert_allclose(d, cal.tip_displacement_m, rtol=1e-4, atol=1e-9)


def test_reproduce_calibrates_when_no_scale_is_given(tmp_path):
    # On tiny, a small target (0.5 mm) keeps the calibration pressures low (~30 kPa); the
    # periodic run then ends at the calibration's load case (P_left = 1.3 values, P_right = 0)
    # after a slow, quasi-static ramp.
    cfg = replace(TINY, pa_per_value=None, calibration_target_m=5e-4)
    results = reproduce(tmp_path / "run", cfg, quiet=True, stages=("periodic",))
    cal = json.loads((tmp_path / "run" / "calibration.json").read_text())
    assert results["pa_per_value"] == pytest.approx(cal["pa_per_value"])
    assert abs(cal["dy_m"] - 5e-4) <= 1e-3 * 5e-4
    assert results["periodic"]["max_abs_dy_m"] == pytest.approx(5e-4, rel=0.05)
    assert "calibrated" in (tmp_path / "run" / "report.md").read_text()


# ------------------------------------------------------------------------------ 3. resume
PERIODIC_CFG = replace(TINY, checkpoint_every_steps=4)


class _Interrupt(Exception):
    pass


def test_resume_after_interruption_matches_uninterrupted_run(tmp_path, monkeypatch):
    ref_dir = tmp_path / "ref"
    ref = reproduce(ref_dir, PERIODIC_CFG, quiet=True, stages=("periodic",))
    ref_csv = read_csv(ref_dir / "periodic" / "periodic.csv")

    # Interrupted run: the 7th step raises, after the checkpoint at step 4 and with CSV rows up
    # to step 6 on disk.
    out = tmp_path / "run"
    real_step = FemArmPlant.step
    calls = {"n": 0}

    def failing_step(self, control, dt):
        calls["n"] += 1
        if calls["n"] == 7:
            raise _Interrupt
        return real_step(self, control, dt)

    monkeypatch.setattr(FemArmPlant, "step", failing_step)
    with pytest.raises(_Interrupt):
        reproduce(out, PERIODIC_CFG, quiet=True, stages=("periodic",))
    assert not (out / "periodic" / "summary.json").exists()
    assert len(read_csv(out / "periodic" / "periodic.csv")["time_s"]) == 7  # t = 0 .. 3 s

    # Resume continues from the step-4 checkpoint: exactly the 6 remaining steps are taken.
    resumed = {"n": 0}

    def counting_step(self, control, dt):
        resumed["n"] += 1
        return real_step(self, control, dt)

    monkeypatch.setattr(FemArmPlant, "step", counting_step)
    res = reproduce(out, resume=True, quiet=True, stages=("periodic",))
    assert resumed["n"] == 6
    d = read_csv(out / "periodic" / "periodic.csv")
    t = d["time_s"]
    assert np.all(np.diff(t) > 0)  # strictly increasing: no duplicated rows
    assert len(t) == len(ref_csv["time_s"]) == 11
    np.testing.assert_allclose(t, ref_csv["time_s"])
    # Bit for bit, with the factorisation held across steps (the FEM default): the plant
    # restarts its Newton history at every checkpoint (FemPlant.restart_point), as the resumed
    # run does from its checkpoint.
    assert PERIODIC_CFG.holds_factor
    for c in ("tip_dx_m", "tip_dy_m", "tip_dz_m", "V1_m3", "newton_iterations", "factorizations"):
        np.testing.assert_array_equal(d[c], ref_csv[c])
    a = np.array(res["periodic"]["initial_tip_displacement_m"])
    np.testing.assert_allclose(a, ref["periodic"]["initial_tip_displacement_m"], rtol=1e-9)
    assert res["periodic"]["max_abs_dy_m"] == pytest.approx(ref["periodic"]["max_abs_dy_m"], rel=1e-9)
    times = _assert_pvd_ok(out / "periodic" / "vtu" / "periodic.pvd")
    np.testing.assert_allclose(times, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0])


# --------------------------------------------------------------------------------- 4. CLI
def test_cli_reproduce_tiny(tmp_path, capsys):
    out = tmp_path / "cli"
    argv = [
        "reproduce",
        "--out",
        str(out),
        "--level",
        "tiny",
        "--pressure-scale",
        "3e4",
        "--periods",
        "0.25",
        "--periodic-dt",
        "1.0",
        "--pi-fem-dt",
        "0.5",
        "--pi-max-time",
        "1.0",
        "--quadrants",
        "Q2",
        "--plant",
        "fem",
        "--order",
        "1",
        "-q",
    ]
    assert main(argv) == 0
    cfg = ExperimentConfig.load(out / "config.json")
    assert cfg.level == "tiny" and cfg.quadrants == ("Q2",) and cfg.pa_per_value == 3e4
    assert cfg.periodic_dt_s == 1.0 and cfg.pi_max_time_s == 1.0
    assert (out / "report.md").is_file() and (out / "pi" / "Q2" / "pi.csv").is_file()
    assert len(read_csv(out / "periodic" / "periodic.csv")["time_s"]) == 6
    # Starting again into the same (now non-empty) folder without --resume is refused.
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and "--resume" in err


def test_cli_run_periodic_tiny(tmp_path):
    out = tmp_path / "periodic_only"
    argv = ["run", "periodic", "--out", str(out), "--level", "tiny", "--pressure-scale", "3e4"]
    argv += ["--periods", "0.1", "--periodic-dt", "1.0", "-q"]
    assert main(argv) == 0
    assert (out / "periodic" / "summary.json").is_file()
    assert not (out / "pi").exists()


def test_cli_resume_of_empty_folder_names_config_json(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert main(["reproduce", "--resume", str(empty)]) == 2
    assert "config.json" in capsys.readouterr().err


def test_cli_into_non_empty_folder_is_refused(tmp_path, capsys, monkeypatch):
    (tmp_path / "something.txt").write_text("x")

    def no_build(*a, **k):
        raise AssertionError("the plant (a default ROM: minutes) was built before the refusal")

    monkeypatch.setattr("softquad.experiments.reproduce.build_arm_plant", no_build)
    assert main(["reproduce", "--out", str(tmp_path), "--level", "tiny", "-q"]) == 2
    assert "not empty" in capsys.readouterr().err
    assert not (tmp_path / "config.json").exists()


def test_reproduce_defaults_to_the_converged_arms_reduced_model():
    """`softquad reproduce` runs coarse tet10 on its ROM (issue 10); `softquad run` keeps the
    config's plain defaults; explicit flags win; --hold-factor asks for the full FEM."""
    from softquad.cli import _config, build_parser
    from softquad.experiments.config import REPRODUCE_DEFAULTS

    parse = build_parser().parse_args
    cfg = _config(parse(["reproduce"]), reproduce=True)
    assert (cfg.level, cfg.order, cfg.plant) == ("coarse", 2, "rom")
    assert cfg == ExperimentConfig.for_reproduce() and REPRODUCE_DEFAULTS == {"order": 2, "plant": "rom"}
    cfg = _config(parse(["reproduce", "--plant", "fem", "--order", "1"]), reproduce=True)
    assert (cfg.order, cfg.plant) == (1, "fem") and cfg == ExperimentConfig()
    cfg = _config(parse(["reproduce", "--hold-factor"]), reproduce=True)
    assert (cfg.order, cfg.plant, cfg.hold_factor) == (2, "fem", True)
    cfg = _config(parse(["run", "pi"]))
    assert (cfg.order, cfg.plant) == (1, "fem")


# ------------------------------------------------------------------------------ 5. config
def test_config_json_round_trip(tmp_path):
    cfg = replace(TINY, quadrants=("Q3", "Q1"), n_arms=4, conforming=True, pa_per_value=None)
    back = ExperimentConfig.from_json(cfg.to_json())
    assert back == cfg and isinstance(back.quadrants, tuple)
    cfg.save(tmp_path / "c.json")
    assert ExperimentConfig.load(tmp_path / "c.json") == cfg
    assert json.loads(cfg.to_json())["quadrants"] == ["Q3", "Q1"]


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"n_arms": 3}, "n_arms"),
        ({"quadrants": ("Q1", "Q5")}, "Q5"),
        ({"periodic_dt_s": -0.1}, "periodic_dt_s"),
        ({"pi_fem_dt_s": 0.0}, "pi_fem_dt_s"),
        ({"vtu_every_s": -1.0}, "vtu_every_s"),
        ({"order": 3}, "order"),
        ({"pa_per_value": -1.0}, "pa_per_value"),
    ],
)
def test_config_rejects_bad_values(changes, field):
    with pytest.raises(SceneError, match=field):
        ExperimentConfig(**changes)


def test_config_rejects_unknown_quadrant_naming_the_field():
    with pytest.raises(SceneError, match="quadrants"):
        ExperimentConfig(quadrants=("Q5",))


def test_config_from_json_rejects_unknown_keys():
    data = json.loads(ExperimentConfig().to_json())
    data["n_armz"] = 4
    with pytest.raises(SceneError, match="n_armz"):
        ExperimentConfig.from_json(json.dumps(data))
    data = json.loads(ExperimentConfig().to_json())
    data["n_arms"] = 3
    with pytest.raises(SceneError, match="n_arms"):
        ExperimentConfig.from_json(json.dumps(data))


def test_config_rejects_zero_checkpoint_interval():
    with pytest.raises(SceneError, match="checkpoint_every_steps"):
        ExperimentConfig(checkpoint_every_steps=0)


def test_report_has_the_discretisation_table(tiny_run):
    """The run's (level, order), the other order and the next finer level are solved, saved
    and tabulated; the run's own gravity sag in the table is the one of its gravity stage."""
    out, results = tiny_run
    cases = json.loads((out / "convergence.json").read_text())
    assert [(c["level"], c["order"]) for c in cases] == [("tiny", 1), ("tiny", 2), ("coarse", 1)]
    saved = json.loads((out / "results.json").read_text())
    np.testing.assert_allclose(cases[0]["gravity_tip_m"], saved["gravity_tip_displacement_m"], rtol=1e-6)
    report = (out / "report.md").read_text()
    assert "## Discretisation (convergence)" in report
    assert "| tiny (this run) | tet4 |" in report
