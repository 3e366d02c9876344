"""`softquad fly` (softquad.cli_fly) with soft arms on the tiny mesh: the run folder is complete.

* trajectory.csv has the documented columns, with the tip deflections and pressures filled in
  (non-zero where the arms deform and the schedule is on);
* summary.json has the issue's keys and the rotor tilt and offset;
* vehicle.pvd lists its VTU frames; each holds the hub boxes and the four arm meshes, in the
  world frame at the hub's pose;
* bad input exits with 2 and names the fix.
"""

from __future__ import annotations

import csv
import json

import meshio
import numpy as np
import pytest

from softquad.cli_fly import main
from softquad.quad.runner import trajectory_columns
from softquad.quad.scenario import load_scenario


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fly") / "hover-morphing"
    args = ["hover-morphing", "--out", str(out), "--arms", "quasi-static", "--level", "tiny"]
    args += ["--duration", "0.02", "--update-every", "2", "--pvd-rate", "250", "--no-plots", "-q"]
    assert main(args) == 0
    return out


def test_trajectory_has_tip_deflections_and_pressures(run):
    with (run / "trajectory.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == trajectory_columns()
    assert len(rows) == 11  # 0.02 s at 500 Hz, both ends
    last = rows[-1]
    tips = np.array([[float(last[f"tip{k}_d{c}_m"]) for c in "xyz"] for k in range(1, 5)])
    assert np.all(np.linalg.norm(tips, axis=1) > 1e-3)  # 65 kPa and the thrust bend every arm (m)
    expected = load_scenario("hover-morphing").pressure(0.02)
    got = np.array([[float(last[f"arm{k}_p{i}_pa"]) for i in range(1, 5)] for k in range(1, 5)])
    np.testing.assert_allclose(got, expected, rtol=1e-9)
    assert got.min() > 6e4  # Pa: all cavities near the 65 kPa offset
    assert all(float(last[f"rotor{i}_tilt_deg"]) > 0.1 for i in range(1, 5))


def test_summary_has_the_issue_keys(run):
    summary = json.loads((run / "summary.json").read_text())
    for key in (
        "rms_position_error_m",
        "max_position_error_m",
        "rms_attitude_error_deg",
        "peak_thrust_n",
        "motor_saturated",
        "max_rotor_tilt_deg",
        "max_rotor_offset_m",
        "wall_s_per_simulated_s",
    ):
        assert key in summary
    assert summary["arms"] == "QuasiStaticArms" and summary["update_every"] == 2
    assert summary["max_tip_deflection_m"] > 1e-3


def test_pvd_holds_the_whole_vehicle_in_the_world(run):
    from softquad.viz.vtk_export import read_pvd

    entries = read_pvd(run / "vehicle.pvd")
    assert len(entries) == 6  # 250 Hz over 0.02 s: t = 0, 4, ..., 20 ms
    mesh = meshio.read(run / entries[-1][1])
    part = mesh.cell_data["part"][0]
    assert set(np.unique(part)) == {0, 1, 2, 3, 4}
    pts = mesh.points[np.unique(mesh.cells[0].data[part == 0])]
    assert 0.9 < pts[:, 2].mean() < 1.1  # the hub flies at z = 1 m


def test_bad_input_exits_with_2(tmp_path, capsys):
    assert main(["no-such-scenario", "--out", str(tmp_path)]) == 2
    assert "scenario" in capsys.readouterr().err
    # 500 Hz control: an arm rate must divide it (the reduced arms step every N control steps)
    assert main(["hover", "--out", str(tmp_path), "--arms", "rom", "--arm-rate", "300"]) == 2


def test_example_scenarios_load():
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "examples" / "flight"
    files = sorted(folder.glob("*.toml"))
    assert [f.stem for f in files] == ["fold-two-arms-fast", "soft-step"]
    for f in files:
        s = load_scenario(f)
        assert s.name == f.stem and s.duration_s > 0
    fold = load_scenario(folder / "fold-two-arms-fast.toml").pressure
    np.testing.assert_allclose(fold(0.25)[:2], np.tile([0.0, 1.3e5, 0.0, 1.3e5], (2, 1)))
    np.testing.assert_allclose(fold(0.25)[2:], 0.0)


def test_the_compliant_mixer_is_a_cli_choice(tmp_path):
    """--mixer compliant runs from the command line and is recorded in the summary; on rigid
    arms it allocates exactly as the morphing mixer (test_quad_mixer_compliant checks why)."""
    summaries = {}
    for mixer in ("morphing", "compliant"):
        out = tmp_path / mixer
        args = ["step", "--out", str(out), "--arms", "rigid", "--mixer", mixer, "--duration", "0.2"]
        assert main([*args, "--no-plots", "--pvd-rate", "0", "-q"]) == 0
        summaries[mixer] = json.loads((out / "summary.json").read_text())
    assert summaries["compliant"]["mixer"] == "compliant"
    for key in ("rms_position_error_m", "max_position_error_m", "peak_thrust_n"):
        assert summaries["compliant"][key] == pytest.approx(summaries["morphing"][key], rel=1e-9, abs=1e-15)
