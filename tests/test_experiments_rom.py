"""The paper's experiments on the reduced-order arm: `softquad run|reproduce --plant rom`.

The tiny-mesh ROM of test_reduced_rom (built once, kept in pytest's cache) is the plant. Checks:
the CLI flags end to end for the periodic and PI experiments, the loader's error for a ROM of
another model, PI at every control step (counted), the full mesh reconstructed only for VTU
output, and the report naming the plant with its measured error against the full FEM.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from test_reduced_rom import tiny_rom_dir

from softquad.cli import main
from softquad.errors import SceneError
from softquad.experiments import reproduce as reproduce_mod
from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.config import ExperimentConfig
from softquad.experiments.reproduce import reproduce, run_estimate
from softquad.plants.rom import RomArmPlant
from softquad.simulate.recorders import read_csv

#: 3e4 Pa per scene value: Pmax = 39 kPa, inside the tiny ROM's training range (0-90 kPa), and
#: a control step of 1 kPa / 3e4 Pa = 33.3 ms (paper_parameters_si).
SCALE = 3e4
DT_C = 1e3 / SCALE


@pytest.fixture(scope="module")
def rom_dir(request):
    return tiny_rom_dir(request.config)


def _base(out) -> list[str]:
    return ["--out", str(out), "--level", "tiny", "--pressure-scale", str(SCALE), "-q"]


def _count_calls(monkeypatch, name):
    calls = {"n": 0}
    original = getattr(RomArmPlant, name)

    if isinstance(original, property):

        def getter(self):
            calls["n"] += 1
            return original.fget(self)

        monkeypatch.setattr(RomArmPlant, name, property(getter))
    else:

        def wrapper(self, *a, **k):
            calls["n"] += 1
            return original(self, *a, **k)

        monkeypatch.setattr(RomArmPlant, name, wrapper)
    return calls


def test_cli_run_periodic_on_the_rom_matches_the_fem_run(tmp_path, rom_dir):
    """`run periodic --plant rom --rom DIR`: the config records the plant, the run follows the
    full FEM run of the same command (the tiny ROM's documented accuracy: <= 2 % of the
    excursion on held-out periodic inputs; here a quarter period at dt 0.5 s, so 5 %)."""
    periodic = ["--periods", "0.25", "--periodic-dt", "0.5", "--no-vtu"]
    rom_out, fem_out = tmp_path / "rom", tmp_path / "fem"
    argv = ["run", "periodic", *_base(rom_out), *periodic, "--plant", "rom", "--rom", rom_dir]
    assert main(argv + ["--no-rom-check"]) == 0
    assert main(["run", "periodic", *_base(fem_out), *periodic]) == 0
    cfg = ExperimentConfig.load(rom_out / "config.json")
    assert cfg.plant == "rom" and cfg.rom == rom_dir and cfg.rom_check is False
    assert ExperimentConfig.load(fem_out / "config.json").plant == "fem"
    r = read_csv(rom_out / "periodic" / "periodic.csv")
    f = read_csv(fem_out / "periodic" / "periodic.csv")
    np.testing.assert_allclose(r["time_s"], f["time_s"])
    np.testing.assert_allclose(r["P2_pa"], f["P2_pa"])
    excursion = np.abs(f["tip_dy_m"] - f["tip_dy_m"][0]).max()
    assert excursion > 1e-4  # the arm moved (m)
    assert np.abs(r["tip_dy_m"] - f["tip_dy_m"]).max() <= 0.05 * excursion
    results = json.loads((rom_out / "results.json").read_text())
    assert results["plant"]["kind"] == "rom" and results["plant"]["rom_dir"] == rom_dir
    assert json.loads((fem_out / "results.json").read_text())["plant"]["kind"] == "fem"
    report = (rom_out / "report.md").read_text()
    assert "## Plant: reduced-order model" in report and "--plant rom" in report
    assert "reduced-order" not in (fem_out / "report.md").read_text()
    assert not (rom_out / "periodic" / "vtu").exists()


def test_rom_run_reports_its_measured_error_against_the_fem(tmp_path, rom_dir):
    """The static check runs by default (the tiny ROM has no documented accuracy); the
    recorded errors are recomputed here from the recorded tips (no trust in the summary) and
    are small where the tiny ROM is trained (test_reduced_rom: <= 2 % statics)."""
    out = tmp_path / "run"
    argv = ["run", "periodic", *_base(out), "--periods", "0.1", "--periodic-dt", "1.0"]
    assert main(argv + ["--no-vtu", "--plant", "rom", "--rom", rom_dir]) == 0
    results = json.loads((out / "results.json").read_text())
    check = results["plant"]["check"]
    assert "documented_accuracy" not in results["plant"]
    cases = {c["case"]: c for c in check["cases"]}
    assert set(cases) == {"gravity", "P0 in all cavities", "periodic extreme"}
    extreme = cases["periodic extreme"]
    # P0 + A = 1.3 values in the left pair (2, 4), P0 - A = 0 in the right pair (1, 3).
    np.testing.assert_allclose(extreme["pressures_pa"], [0.0, 1.3 * SCALE, 0.0, 1.3 * SCALE])
    for c in cases.values():
        err = np.linalg.norm(np.subtract(c["rom_tip_m"], c["fem_tip_m"]))
        assert c["tip_error_m"] == pytest.approx(err)
        assert c["tip_error_pct"] == pytest.approx(100 * err / np.linalg.norm(c["fem_tip_m"]))
    assert extreme["tip_error_pct"] <= 3.0 and extreme["volume_error_max_pct"] <= 3.0
    assert np.linalg.norm(extreme["fem_tip_m"]) > 2e-4  # the tip moved (0.7 mm on tiny at 39 kPa)
    report = (out / "report.md").read_text()
    assert "Measured in this run" in report and "| periodic extreme |" in report


def test_documented_accuracy_only_for_the_default_rom(rom_dir):
    from softquad.experiments.rom_info import describe_plant

    cfg = ExperimentConfig(level="tiny", plant="rom", rom=rom_dir)
    info = describe_plant(build_arm_plant(cfg), cfg)
    assert info["kind"] == "rom" and info["n_modes"] >= 1
    assert 0 < info["elements_sampled"] <= info["elements_total"]
    assert "documented_accuracy" not in info  # built on tiny with test settings


def test_cli_pi_on_the_rom_steps_the_plant_at_every_control_step(tmp_path, rom_dir, monkeypatch):
    """With the ROM there is no quasi-static predictor: the plant is stepped once per control
    step (dt_c = 1 kPa / scale), --pi-fem-dt does not apply, a CSV row per --output-every steps."""
    steps = _count_calls(monkeypatch, "step")
    out = tmp_path / "pi"
    argv = ["run", "pi", *_base(out), "--plant", "rom", "--rom", rom_dir, "--no-vtu"]
    argv += ["--quadrants", "Q1", "--pi-max-time", "1.0", "--pi-fem-dt", "0.5", "--output-every", "3"]
    assert main(argv + ["--no-rom-check"]) == 0
    summ = json.loads((out / "pi" / "Q1" / "summary.json").read_text())
    assert summ["control_dt_s"] == pytest.approx(DT_C) and summ["fem_dt_s"] == pytest.approx(DT_C)
    assert not summ["converged"] and not summ["stopped_unreachable"]  # ran the full second
    n = int(np.ceil(1.0 / summ["control_dt_s"]))  # 30 (or 31, by rounding) control steps
    assert n in (30, 31) and steps["n"] == n
    assert summ["final_time_s"] == pytest.approx(n * DT_C)
    d = read_csv(out / "pi" / "Q1" / "pi.csv")
    np.testing.assert_allclose(np.diff(d["time_s"])[:-1], 3 * DT_C)
    assert "at every control step" in (out / "report.md").read_text()


def test_fem_pi_keeps_the_quasi_static_scheme(tmp_path):
    """--plant fem (the default): the FEM is stepped every pi_fem_dt_s, the controller in between."""
    out = tmp_path / "fem_pi"
    argv = ["run", "pi", "--out", str(out), "--level", "tiny", "--pressure-scale", str(SCALE), "-q"]
    argv += ["--quadrants", "Q1", "--pi-max-time", "1.0", "--pi-fem-dt", "0.5", "--no-vtu"]
    assert main(argv) == 0
    summ = json.loads((out / "pi" / "Q1" / "summary.json").read_text())
    assert summ["fem_dt_s"] == pytest.approx(15 * DT_C)  # round(0.5 s / 33.3 ms) = 15 steps
    assert summ["fem_steps"] == int(np.ceil(1.0 / summ["fem_dt_s"]))  # 2 (3 by rounding)
    assert "quasi-static pressure sensitivity" in (out / "report.md").read_text()


def test_rom_of_another_model_is_refused_naming_the_difference(tmp_path, rom_dir, capsys):
    out = tmp_path / "bad"
    argv = ["run", "periodic", *_base(out), "--plant", "rom", "--rom", rom_dir]
    assert main(argv + ["--materials", "physical"]) == 2
    err = capsys.readouterr().err
    assert "materials" in err and "softquad rom build" in err
    assert not (out / "config.json").exists()  # refused before the run folder is made
    # --rom without --plant rom is a mistake, not silently ignored.
    assert main(["run", "periodic", *_base(tmp_path / "b2"), "--rom", rom_dir]) == 2
    assert "--plant rom" in capsys.readouterr().err


def test_plant_rom_without_rom_uses_the_default_rom(tmp_path, rom_dir, monkeypatch):
    import softquad.reduced.arm_rom as arm_rom

    asked = []

    def fake_default(level, order, materials, show_progress=True):
        asked.append((level, order, materials))
        return rom_dir

    monkeypatch.setattr(arm_rom, "default_rom", fake_default)
    out = tmp_path / "default"
    argv = ["run", "periodic", *_base(out), "--plant", "rom", "--no-rom-check"]
    assert main(argv + ["--periods", "0.1", "--periodic-dt", "1.0", "--no-vtu"]) == 0
    assert asked and asked[0] == ("tiny", 1, "paper")
    results = json.loads((out / "results.json").read_text())
    assert results["plant"]["default_rom"] is True and results["plant"]["rom_dir"] == rom_dir


def test_full_mesh_is_reconstructed_only_for_vtu_output(tmp_path, rom_dir, monkeypatch):
    """Four arms on one ROM: without VTU the full state is never reconstructed and the full
    four-arm System never built; with VTU each written step reconstructs it once."""
    state_calls = _count_calls(monkeypatch, "state")
    base = ExperimentConfig(
        level="tiny",
        n_arms=4,
        plant="rom",
        rom=rom_dir,
        rom_check=False,
        pa_per_value=SCALE,
        periodic_periods=0.25,
        periodic_dt_s=0.5,
        vtu_every_s=1.0,
        quadrants=("Q2",),
        pi_max_time_s=0.5,
    )
    plants = []

    def recording_build(config, show_progress=True):
        plants.append(build_arm_plant(config, show_progress))
        return plants[-1]

    monkeypatch.setattr(reproduce_mod, "build_arm_plant", recording_build)
    cfg = replace(base, write_vtu=False)
    reproduce(tmp_path / "novtu", cfg, quiet=True)
    (plant,) = plants
    assert run_estimate(cfg, plant, ("periodic", "pi")).vtu_files == 0
    assert state_calls["n"] == 0
    assert plant._full_system is None
    assert not (tmp_path / "novtu" / "periodic" / "vtu").exists()
    state_calls["n"] = 0
    reproduce(tmp_path / "vtu", base, quiet=True, stages=("periodic",))
    pvd = tmp_path / "vtu" / "periodic" / "vtu" / "periodic.pvd"
    assert pvd.is_file()
    from softquad.viz.vtk_export import read_pvd

    assert state_calls["n"] == len(read_pvd(pvd)) == 6  # t = 0, 1, ..., 5 s (vtu_every_s)


def test_config_validates_plant_and_rom():
    with pytest.raises(SceneError, match="plant"):
        ExperimentConfig(plant="sofa")
    with pytest.raises(SceneError, match="--plant rom"):
        ExperimentConfig(rom="somewhere")
    cfg = ExperimentConfig(plant="rom", rom="x", rom_check=True)
    assert ExperimentConfig.from_json(cfg.to_json()) == cfg


def test_cli_rom_info_is_wired(rom_dir, capsys):
    from softquad.reduced.model_file import load_reduced_model

    assert main(["rom", "info", rom_dir]) == 0
    rom = load_reduced_model(rom_dir)
    assert f"{rom.n_modes} modes of {rom.n_reduced} unknowns" in capsys.readouterr().out


def test_the_default_models_are_recognised_by_their_settings():
    """The documented accuracy goes with the default coarse model of each order: its training
    and build settings, not its folder; any other setting gets none."""
    from types import SimpleNamespace

    from softquad.experiments.rom_info import _is_default_rom
    from softquad.reduced.arm_rom import default_build, default_training

    def fake(order, **build_changes):
        b = replace(default_build(order), **build_changes)
        training = {
            "inputs": default_training(order).to_json(),
            "build": {"wall_tolerance": b.wall_tolerance},
        }
        return SimpleNamespace(
            training=training, pod_tolerance=b.pod_tolerance, ecsw_tolerance=b.ecsw_tolerance
        )

    for order in (1, 2):
        arm = {"level": "coarse", "order": order, "materials": "paper"}
        assert _is_default_rom(fake(order), arm)
        assert not _is_default_rom(fake(order, wall_tolerance=0.004), arm)
        assert not _is_default_rom(fake(order, pod_tolerance=1e-4), arm)
        assert not _is_default_rom(fake(order), {**arm, "level": "tiny"})
    # the order-2 model is not the order-1 one: its training is to 60 kPa
    assert not _is_default_rom(fake(2), {"level": "coarse", "order": 1, "materials": "paper"})
