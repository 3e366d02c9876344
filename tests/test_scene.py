"""Scene files and `softquad solve`: the example runs, outputs are well formed, the physics
agrees with beam theory, and every kind of bad input gives its own error."""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
from pathlib import Path

import meshio
import numpy as np
import pytest

from softquad.cli_solve import run_solve
from softquad.errors import SceneError
from softquad.mesh.generate import box_mesh
from softquad.mesh.io import write_mesh
from softquad.scene import build_model, load_scene, run_scene
from softquad.viz.vtk_export import read_pvd

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "cantilever_cavity"


def _solve(scene: Path, out: Path) -> int:
    return run_solve(argparse.Namespace(scene=scene, out=out, quiet=True))


def _rows(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _make_mesh_module():
    spec = importlib.util.spec_from_file_location("cc_make_mesh", EXAMPLE / "make_mesh.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def example_dir(tmp_path_factory) -> Path:
    """The example's scene next to a coarse version of its mesh (8 mm elements)."""
    d = tmp_path_factory.mktemp("cantilever_cavity")
    _make_mesh_module().main(["--mesh-size", "8", "--out", str(d / "part.msh")])
    text = (EXAMPLE / "scene.toml").read_text()
    assert "load_steps = 5" in text
    (d / "scene.toml").write_text(text.replace("load_steps = 5", "load_steps = 2"))
    return d


# ------------------------------------------------------------------------------ the example
def test_example_solve_writes_all_outputs(example_dir, tmp_path):
    out = tmp_path / "out"
    assert _solve(example_dir / "scene.toml", out) == 0

    with (out / "probes.csv").open() as f:
        assert f.readline().strip() == "time_s,probe,ux_m,uy_m,uz_m"
    rows = _rows(out / "probes.csv")
    assert [(float(r["time_s"]), r["probe"]) for r in rows] == [
        (0.5, "tip"),
        (0.5, "mid"),
        (1.0, "tip"),
        (1.0, "mid"),
    ]
    tip = [float(r["uz_m"]) for r in rows if r["probe"] == "tip"]
    assert tip[1] < tip[0] < 0  # gravity (and the cavity above mid-plane) bend it down

    with (out / "cavities.csv").open() as f:
        assert f.readline().strip() == "time_s,cavity,pressure_pa,volume_m3"
    cav = _rows(out / "cavities.csv")
    assert [float(r["pressure_pa"]) for r in cav] == [1.0e4, 2.0e4]  # scaled by load factor
    v = [float(r["volume_m3"]) for r in cav]
    assert v[1] > v[0] > 70e-3 * 10e-3 * 6e-3  # inflates beyond the rest volume (m^3)

    entries = read_pvd(out / "solution.pvd")
    assert [t for t, _ in entries] == [0.5, 1.0]
    for _, f in entries:
        assert (out / f).is_file()
    last = meshio.read(out / entries[-1][1])
    assert last.point_data["displacement_m"].shape == (len(last.points), 3)
    assert last.cells[0].type == "tetra10"

    assert (out / "scene.toml").read_text() == (example_dir / "scene.toml").read_text()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed"
    assert summary["steps_completed"] == 2
    assert summary["mesh"]["element"] == "tet10"
    assert summary["final"]["probes_m"]["tip"][2] == pytest.approx(tip[1])


def test_static_pressure_schedule_uses_load_factor_as_time(example_dir, tmp_path):
    text = (example_dir / "scene.toml").read_text()
    text = text.replace('element = "tet10"', 'element = "tet4"')
    text = text.replace("pressure = 2.0e4 ", "times = [0.0, 0.5, 1.0]\nvalues = [0.0, 3.0e4, 1.0e4] ")
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    (tmp_path / "part.msh").write_bytes((example_dir / "part.msh").read_bytes())
    res = run_scene(scene, tmp_path / "out", progress=False)
    assert res.cavity_pressures[:, 0].tolist() == [3.0e4, 1.0e4]
    assert res.cavity_volumes[0, 0] > res.cavity_volumes[1, 0]


# ------------------------------------------------------------------------------ physics
def _beam_scene(tmp_path: Path, solve: str, law: str = "linear", extra: str = "") -> Path:
    return _write(
        tmp_path,
        f"""
[mesh]
file = "beam.vtu"
unit = "mm"
element = "tet10"

[[material]]
region = "*"
law = "{law}"
youngs_modulus = 1.0e6
poisson_ratio = 0.0
density = 1000.0

[[fixed]]
box = [0.0, 0.0, 0.0, 0.0, 10.0, 10.0]

[gravity]
acceleration = [0.0, 0.0, -9.81]

[solve]
{solve}

[[probe]]
name = "tip"
point = [200.0, 5.0, 5.0]
{extra}
""",
    )


@pytest.fixture()
def beam_mesh(tmp_path) -> Path:
    """A 200 x 10 x 10 mm box (file in mm), 20 x 1 x 1 hexes of 6 tets."""
    write_mesh(tmp_path / "beam.vtu", box_mesh((200.0, 10.0, 10.0), (20, 1, 1)))
    return tmp_path / "beam.vtu"


def test_gravity_cantilever_matches_beam_theory(tmp_path, beam_mesh):
    """Tip deflection of a clamped slender beam under its weight, linear law, nu = 0:
    Timoshenko  w = q L^4 / (8 E I) + q L^2 / (2 kappa G A),  q = rho g A, kappa = 5/6."""
    res = run_scene(_beam_scene(tmp_path, 'kind = "static"'), tmp_path / "out", progress=False)
    L, h, E, rho, g = 0.2, 0.01, 1.0e6, 1000.0, 9.81
    A, inertia, G = h * h, h**4 / 12, E / 2
    q = rho * g * A
    w = q * L**4 / (8 * E * inertia) + q * L**2 / (2 * 5 / 6 * G * A)
    uz = res.probe_displacements[-1, 0, 2]
    assert uz < 0
    assert uz == pytest.approx(-w, rel=0.02)
    assert res.summary["total_mass_kg"] == pytest.approx(rho * A * L)


def test_dynamic_run_rows_and_sofa_integrator(tmp_path, beam_mesh):
    solve = """kind = "dynamic"
dt = 0.01
duration = 0.05
integrator = "sofa"
output_every = 2
rayleigh_mass = 1.0"""
    res = run_scene(_beam_scene(tmp_path, solve, law="corotational"), tmp_path / "o", False)
    # t = 0 (rest), every 2nd step, and the last step.
    assert res.times == pytest.approx([0.0, 0.02, 0.04, 0.05])
    rows = _rows(tmp_path / "o" / "probes.csv")
    assert [float(r["time_s"]) for r in rows] == pytest.approx([0.0, 0.02, 0.04, 0.05])
    uz = res.probe_displacements[:, 0, 2]
    assert uz[0] == 0.0 and np.all(np.diff(uz) < 0)  # released from rest, it starts to fall
    assert not (tmp_path / "o" / "cavities.csv").exists()
    assert len(read_pvd(tmp_path / "o" / "solution.pvd")) == 4


# ------------------------------------------------------------------------------ bad input
def _write(d: Path, text: str, name: str = "scene.toml") -> Path:
    p = d / name
    p.write_text(text)
    return p


BASE = """
[mesh]
file = "part.msh"
unit = "mm"

[[material]]
region = "body"
law = "neo_hookean"
mu = 1.0e5
lambda = 9.0e5
density = 1080.0

[[fixed]]
group = "clamp"

[[pressure]]
surface = "cavity"
pressure = 2.0e4

[solve]
kind = "static"
load_steps = 2

[[probe]]
name = "tip"
point = [100.0, 10.0, 10.0]
"""

DYNAMIC = 'kind = "dynamic"\ndt = 0.01\nduration = 0.1\nintegrator = "implicit_euler"'

# (id, old text, new text, distinctive parts of the message)
BAD = [
    ("toml-syntax", 'unit = "mm"', 'unit = "mm', ["TOML syntax error", "line 4"]),
    ("unknown-top", "[mesh]", "[meshes]\n[mesh]", ["meshes", "did you mean 'mesh'"]),
    ("unknown-nested", "density = 1080.0", "densty = 1080.0", ["material[0].densty", "'density'"]),
    ("unknown-solve", "load_steps = 2", "load_step = 2", ["solve.load_step", "'load_steps'"]),
    (
        "missing-file",
        'file = "part.msh"',
        'file = "nope.msh"',
        ["mesh file not found", "/nope.msh"],
    ),
    ("unit", 'unit = "mm"', 'unit = "km"', ["mesh.unit", "'km'", "['m', 'dm', 'cm', 'mm', 'um']"]),
    ("element", 'unit = "mm"', 'unit = "mm"\nelement = "tet20"', ["mesh.element", "tet10"]),
    ("law", '"neo_hookean"', '"neohookean"', ["material[0].law", "stable_neo_hookean", "mean"]),
    ("density", "density = 1080.0", "density = -1.0", ["material[0].density", "> 0 kg/m^3"]),
    ("mu", "mu = 1.0e5", "mu = 0.0", ["material[0].mu", "must be > 0 Pa"]),
    (
        "nu",
        "mu = 1.0e5\nlambda = 9.0e5",
        "youngs_modulus = 3e5\npoisson_ratio = 0.5",
        ["material[0].poisson_ratio", "[0, 0.5)"],
    ),
    ("both", "mu = 1.0e5", "mu = 1.0e5\nyoungs_modulus = 3e5", ["gives both", "not both"]),
    ("neither", "mu = 1.0e5\nlambda = 9.0e5", "", ["gives no elastic constants"]),
    ("single-table", "[[material]]", "[material]", ["[[material]]", "double brackets"]),
    ("region", 'region = "body"', 'region = "arm"', ["material[0].region", "'arm'", "['body']"]),
    ("group", 'group = "clamp"', 'group = "clmp"', ["fixed[0].group", "'clmp'", "'clamp'"]),
    (
        "group-and-box",
        'group = "clamp"',
        'group = "clamp"\nbox = [0, 0, 0, 1, 1, 1]',
        ["fixed[0]", "exactly one of group or box"],
    ),
    (
        "box-empty",
        'group = "clamp"',
        "box = [200.0, 0.0, 0.0, 300.0, 20.0, 20.0]",
        ["fixed[0].box", "selects no nodes", "mesh's unit"],
    ),
    ("components", 'group = "clamp"', 'group = "clamp"\ncomponents = ["w"]', ["components"]),
    ("open-surface", 'surface = "cavity"', 'surface = "clamp"', ["pressure[0]", "not a closed"]),
    (
        "lengths",
        "pressure = 2.0e4",
        "times = [0.0, 1.0, 2.0]\nvalues = [0.0, 1.0]",
        ["pressure[0].values", "2 entries but times has 3"],
    ),
    (
        "times-order",
        "pressure = 2.0e4",
        "times = [0.0, 1.0, 1.0]\nvalues = [0.0, 1.0, 2.0]",
        ["pressure[0].times", "increase strictly"],
    ),
    ("probe-outside", "[100.0, 10.0, 10.0]", "[200.0, 10.0, 10.0]", ["probe[0].point", "outside"]),
    ("kind", 'kind = "static"', 'kind = "quasistatic"', ["solve.kind", "['static', 'dynamic']"]),
    ("load-steps", "load_steps = 2", "load_steps = 0", ["solve.load_steps", ">= 1"]),
    (
        "integrator",
        'kind = "static"\nload_steps = 2',
        DYNAMIC.replace("implicit_euler", "rk4"),
        ["solve.integrator", "'sofa'"],
    ),
    (
        "dt",
        'kind = "static"\nload_steps = 2',
        DYNAMIC.replace("0.01", "-0.01"),
        ["solve.dt", "> 0 s"],
    ),
    (
        "duration",
        'kind = "static"\nload_steps = 2',
        DYNAMIC.replace("duration = 0.1", "duration = 0"),
        ["solve.duration", "> 0 s"],
    ),
    (
        "wrong-kind-key",
        'kind = "static"\nload_steps = 2',
        DYNAMIC + "\nload_steps = 3",
        ["solve.load_steps", "only to kind = 'static'"],
    ),
    (
        "hold-factor-sofa",
        'kind = "static"\nload_steps = 2',
        DYNAMIC.replace("implicit_euler", "sofa") + "\nhold_factor = true",
        ["solve.hold_factor", "only to integrator = 'implicit_euler'"],
    ),
    (
        "hold-factor-type",
        'kind = "static"\nload_steps = 2',
        DYNAMIC + '\nhold_factor = "yes"',
        ["solve.hold_factor", "true or false"],
    ),
    (
        "checkpoint-every",
        'kind = "static"\nload_steps = 2',
        DYNAMIC + "\ncheckpoint_every = 0",
        ["solve.checkpoint_every", ">= 1"],
    ),
    (
        "checkpoint-every-static",
        "load_steps = 2",
        "load_steps = 2\ncheckpoint_every = 5",
        ["solve.checkpoint_every", "only to kind = 'dynamic'"],
    ),
    (
        "duplicate-probe",
        "point = [100.0, 10.0, 10.0]",
        'point = [100.0, 10.0, 10.0]\n[[probe]]\nname = "tip"\npoint = [50.0, 10.0, 3.0]',
        ["probe[1].name", "'tip' is also used by probe[0]"],
    ),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_scene_gives_specific_error(example_dir, tmp_path, case):
    _, old, new, expected = case
    assert old in BASE
    scene = _write(example_dir, BASE.replace(old, new), f"bad_{case[0]}.toml")
    with pytest.raises(SceneError) as info:
        build_model(load_scene(scene))
    msg = str(info.value)
    for part in expected:
        assert part in msg, f"{part!r} not in: {msg}"
    assert "Fix:" in msg


def test_base_scene_is_valid_and_cli_reports_bad_scene(example_dir, tmp_path, capsys):
    good = _write(example_dir, BASE, "good.toml")
    built = build_model(load_scene(good))
    assert built.model.cavity_names == ["cavity"]
    bad = _write(example_dir, BASE.replace("mu = 1.0e5", "mu = -1.0"), "bad_cli.toml")
    assert _solve(bad, tmp_path / "out") == 2
    assert "material[0].mu" in capsys.readouterr().err


def test_missing_scene_file_names_absolute_path(tmp_path):
    with pytest.raises(SceneError, match="does not exist") as info:
        load_scene(tmp_path / "absent.toml")
    assert str((tmp_path / "absent.toml").resolve()) in str(info.value)


def test_region_without_material(tmp_path):
    mesh = box_mesh((2.0, 1.0, 1.0), (2, 1, 1))
    centroids = mesh.points[mesh.tets].mean(axis=1)
    regions = np.where(centroids[:, 0] < 1.0, 1, 2)
    write_mesh(tmp_path / "two.msh", mesh.replace(tet_regions=regions, region_names={"a": 1, "b": 2}))
    scene = _write(
        tmp_path,
        """
[mesh]
file = "two.msh"
[[material]]
region = "a"
law = "linear"
mu = 1.0e5
lambda = 1.0e5
density = 1000.0
""",
    )
    with pytest.raises(SceneError, match=r"regions \['b'\] have no material"):
        build_model(load_scene(scene))


def test_dynamic_pressure_schedule_in_time(example_dir, tmp_path):
    text = (example_dir / "scene.toml").read_text()
    text = text.replace('element = "tet10"', 'element = "tet4"')
    text = text.replace("pressure = 2.0e4 ", "times = [0.0, 0.02]\nvalues = [0.0, 2.0e4] ")
    text = text.replace('kind = "static"', 'kind = "dynamic"\ndt = 0.01\nduration = 0.03\nlumped_mass = true')
    text = text.replace("load_steps = 2", "")
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    (tmp_path / "part.msh").write_bytes((example_dir / "part.msh").read_bytes())
    res = run_scene(scene, tmp_path / "out", progress=False)
    assert res.times == pytest.approx([0.0, 0.01, 0.02, 0.03])
    # Piecewise linear in time, held after the last time; the pressure at the end of a step.
    assert res.cavity_pressures[:, 0] == pytest.approx([0.0, 1.0e4, 2.0e4, 2.0e4])
    rows = _rows(tmp_path / "out" / "cavities.csv")
    assert [float(r["pressure_pa"]) for r in rows] == pytest.approx([0.0, 1.0e4, 2.0e4, 2.0e4])
    assert np.all(np.diff(res.cavity_volumes[:, 0]) > 0)
