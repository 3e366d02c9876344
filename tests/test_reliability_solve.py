"""Reliability of `softquad solve` runs (issue 9): exact resume from a checkpoint, the status
left in summary.json by interruptions and unexpected errors, bounded runs, stale outputs,
load-step names in errors and numerical exceptions turned into ConvergenceErrors.

Each test reproduces the behaviour the issue reported; before the fixes each of them failed
(resume: `solve --resume` did not exist; status: "running" after an exception; size: 1e9
steps accepted; stale VTUs kept; LinAlgError escaped Newton).
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import softquad
from softquad.errors import ConvergenceError, SceneError
from softquad.mesh.generate import box_mesh
from softquad.mesh.io import write_mesh
from softquad.scene import load_scene, resume_scene, run_scene
from softquad.simulate.budget import MAX_STEPS, RunEstimate, check_run_size

SRC = Path(softquad.__file__).resolve().parents[1]

#: Keys of summary.json that record when and how long, not what was computed.
VOLATILE = {"wall_s", "started_at", "ended_at", "resumed_from_step"}


@pytest.fixture(autouse=True)
def _scipy_solver(monkeypatch):
    """In-process runs use SciPy's LU: bit-for-bit reproducible, so a comparison tests resume
    and not PARDISO's run-to-run round-off (tests/test_reliability_determinism.py)."""
    monkeypatch.setenv("SOFTQUAD_LINEAR_SOLVER", "scipy")


def _beam(folder: Path, solve: str, material: str = "", loads: str = "") -> Path:
    """A 100 x 10 x 10 mm box beam (10 x 1 x 1 hexes of 6 tets), clamped at x = 0, gravity -z."""
    if not (folder / "beam.msh").exists():
        write_mesh(folder / "beam.msh", box_mesh((0.1, 0.01, 0.01), (10, 1, 1)), unit="mm")
    material = material or 'law = "neo_hookean"\nmu = 1.0e5\nlambda = 4.0e5\ndensity = 1080.0'
    text = f"""
[mesh]
file = "beam.msh"
unit = "mm"

[[material]]
region = "*"
{material}

[[fixed]]
group = "x_min"

[gravity]
acceleration = [0.0, 0.0, -9.81]
{loads}
[solve]
{solve}

[[probe]]
name = "tip"
point = [100.0, 5.0, 5.0]

[[probe]]
name = "mid"
point = [50.0, 5.0, 5.0]
"""
    path = folder / "scene.toml"
    path.write_text(text)
    return path


DYNAMIC = (
    'kind = "dynamic"\ndt = 0.005\nduration = 0.06\noutput_every = 2\ncheckpoint_every = 2\n'
    "rayleigh_mass = 2.0"
)


def _files(d: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(d.iterdir()) if p.suffix in (".csv", ".pvd", ".vtu")}


def _summary(d: Path) -> dict:
    s = json.loads((d / "summary.json").read_text())
    return {k: v for k, v in s.items() if k not in VOLATILE}


def _assert_same_run(a: Path, b: Path) -> None:
    fa, fb = _files(a), _files(b)
    assert sorted(fa) == sorted(fb)
    for name in fa:
        assert fa[name] == fb[name], f"{name} differs after the resume"
    sa, sb = _summary(a), _summary(b)
    sb["scene"] = sa["scene"]  # the same scene file, or its copy in another folder
    assert sa == sb


class _Killed(BaseException):
    """Stands for SIGKILL in process: nothing is closed or finished by the loop."""


def _kill_at_step(monkeypatch, k_kill: int) -> None:
    from softquad.scene import run as run_module

    original = run_module._RunLog.__call__

    def call(self, rec):
        if rec.k == k_kill:  # after the recorders of step k, before its checkpoint
            raise _Killed(f"killed at step {k_kill}")
        return original(self, rec)

    monkeypatch.setattr(run_module._RunLog, "__call__", call)


# ------------------------------------------------------------------------------ resume
@pytest.mark.parametrize("k_kill", [3, 4, 12], ids=["between-checkpoints", "at-a-checkpoint", "last-step"])
def test_dynamic_resume_equals_uninterrupted_run(tmp_path, monkeypatch, k_kill):
    scene = _beam(tmp_path, DYNAMIC)
    ref = run_scene(scene, tmp_path / "A", progress=False)
    with monkeypatch.context() as m:
        _kill_at_step(m, k_kill)
        with pytest.raises(_Killed):
            run_scene(scene, tmp_path / "B", progress=False)
    assert (tmp_path / "B" / "checkpoint.npz").exists()
    res = resume_scene(tmp_path / "B", progress=False)
    assert res.summary["status"] == "completed"
    assert res.summary["resumed_from_step"] == 2 * ((k_kill - 1) // 2)  # the last checkpoint
    _assert_same_run(tmp_path / "A", tmp_path / "B")
    # The arrays of a resumed run come from its CSV files (12 significant digits).
    assert res.times == pytest.approx(ref.times, abs=0, rel=1e-12)
    assert res.probe_displacements == pytest.approx(ref.probe_displacements, rel=1e-10, abs=1e-16)


def test_static_resume_and_resuming_a_completed_run(tmp_path, monkeypatch):
    scene = _beam(tmp_path, 'kind = "static"\nload_steps = 4')
    run_scene(scene, tmp_path / "A", progress=False)
    with monkeypatch.context() as m:
        _kill_at_step(m, 3)
        with pytest.raises(_Killed):
            run_scene(scene, tmp_path / "B", progress=False)
    resume_scene(tmp_path / "B", progress=False)
    _assert_same_run(tmp_path / "A", tmp_path / "B")
    # Resuming a completed run changes nothing (no duplicated last row).
    again = resume_scene(tmp_path / "B", progress=False)
    assert again.summary["status"] == "completed"
    _assert_same_run(tmp_path / "A", tmp_path / "B")


def test_resume_refuses_a_changed_mesh_and_a_foreign_folder(tmp_path, monkeypatch):
    scene = _beam(tmp_path, DYNAMIC)
    with monkeypatch.context() as m:
        _kill_at_step(m, 5)
        with pytest.raises(_Killed):
            run_scene(scene, tmp_path / "B", progress=False)
    write_mesh(tmp_path / "beam.msh", box_mesh((0.1, 0.01, 0.01), (12, 1, 1)), unit="mm")
    with pytest.raises(SceneError, match="changed since the run started"):
        resume_scene(tmp_path / "B", progress=False)
    (tmp_path / "other").mkdir()
    with pytest.raises(SceneError, match="not the folder of a `softquad solve` run"):
        resume_scene(tmp_path / "other", progress=False)


def _cli(args, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return subprocess.Popen(
        [sys.executable, "-m", "softquad", "solve", *map(str, args)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


def _rows(path: Path) -> int:
    try:
        return path.read_text().count("\n")
    except FileNotFoundError:
        return 0


def _signal_after_rows(proc: subprocess.Popen, csv: Path, rows: int, sig: int, timeout: float = 120):
    t0 = time.monotonic()
    while proc.poll() is None and _rows(csv) < rows:
        assert time.monotonic() - t0 < timeout, "the run wrote no rows in time"
        time.sleep(0.02)
    assert proc.poll() is None, "the run ended before the signal: make it longer"
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    return proc.returncode, out, err


def test_cli_sigkill_sigterm_and_resume_give_the_uninterrupted_files(tmp_path):
    """SIGKILL (summary left at "running"), then SIGTERM during the resumed run (exit 130,
    "interrupted", a hint that works), then --resume to the end: the files equal a run that was
    never interrupted."""
    scene = _beam(tmp_path, 'kind = "dynamic"\ndt = 0.002\nduration = 0.2\nrayleigh_mass = 2.0')
    ref = _cli([scene, "--out", tmp_path / "A", "-q"])
    assert ref.wait(timeout=300) == 0, ref.stderr.read()
    B = tmp_path / "B"
    rc, _, _ = _signal_after_rows(_cli([scene, "--out", B, "-q"]), B / "probes.csv", 40, signal.SIGKILL)
    assert rc == -signal.SIGKILL
    assert json.loads((B / "summary.json").read_text())["status"] == "running"
    rc, _, err = _signal_after_rows(_cli(["--resume", B, "-q"]), B / "probes.csv", 120, signal.SIGTERM)
    assert rc == 130, err
    assert f"softquad solve --resume {B.resolve()}" in err
    s = json.loads((B / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["ended_at"] and s["resume"].endswith(str(B.resolve()))
    assert 0 < s["final"]["time_s"] < 0.2
    done = _cli(["--resume", B, "-q"])
    out, err = done.communicate(timeout=300)
    assert done.returncode == 0, err
    assert "resumed at step" in out
    _assert_same_run(tmp_path / "A", B)


# ------------------------------------------------------------------------------ status
def test_unexpected_exception_leaves_status_failed(tmp_path, monkeypatch):
    from softquad.plants.fem import FemPlant

    original = FemPlant.step

    def step(self, control, dt):
        if self.state.time > 0.012:
            raise RuntimeError("a bug deep inside")
        return original(self, control, dt)

    monkeypatch.setattr(FemPlant, "step", step)
    with pytest.raises(RuntimeError):
        run_scene(_beam(tmp_path, DYNAMIC), tmp_path / "out", progress=False)
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["status"] == "failed"
    assert s["error"] == "RuntimeError: a bug deep inside"
    assert s["ended_at"] and s["steps_completed"] == 3


def test_keyboard_interrupt_writes_interrupted_with_its_time(tmp_path, monkeypatch):
    from softquad.plants.fem import FemPlant

    original = FemPlant.step

    def step(self, control, dt):
        if self.state.time > 0.022:
            raise KeyboardInterrupt
        return original(self, control, dt)

    monkeypatch.setattr(FemPlant, "step", step)
    with pytest.raises(KeyboardInterrupt):
        run_scene(_beam(tmp_path, DYNAMIC), tmp_path / "out", progress=False)
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["ended_at"]
    assert s["final"]["time_s"] == pytest.approx(0.025)  # the last completed step (not on file)
    assert s["steps_completed"] == 5


# ------------------------------------------------------------------------------ size
def test_unbounded_run_is_refused_before_it_starts(tmp_path):
    scene = _beam(tmp_path, 'kind = "dynamic"\ndt = 1e-9\nduration = 1.0')
    with pytest.raises(SceneError) as info:
        run_scene(scene, tmp_path / "out", progress=False)
    msg = str(info.value)
    assert "1,000,000,000 steps (limit 1,000,000)" in msg
    assert "TB of output" in msg and "--force" in msg and "Fix:" in msg
    assert not (tmp_path / "out").exists()  # refused before anything is written
    p = _cli([scene, "--out", tmp_path / "out", "-q"])
    _, err = p.communicate(timeout=120)
    assert p.returncode == 2 and "run too large" in err


def test_check_run_size_limits_and_force():
    check_run_size(RunEstimate(MAX_STEPS, 0, 0, 0, 0))
    with pytest.raises(SceneError, match="steps"):
        check_run_size(RunEstimate(MAX_STEPS + 1))
    with pytest.raises(SceneError, match="GB of output"):
        check_run_size(RunEstimate(10, 10, 0, 10, int(30e9)))
    check_run_size(RunEstimate(10**9, 0, 0, 10**9, 10**15), force=True)


def test_output_estimate_bounds_what_a_run_writes(tmp_path):
    """The estimate is an upper bound of the files a run writes, and not a loose one."""
    res = run_scene(_beam(tmp_path, DYNAMIC), tmp_path / "out", progress=False)
    written = sum(len(b) for b in _files(tmp_path / "out").values())
    est = res.summary["estimate"]
    assert est["n_steps"] == 12 and est["vtu_files"] == 7 and est["csv_rows"] == 14
    assert written <= est["output_bytes_upper_bound"] <= 4 * written


# ------------------------------------------------------------------------------ stale files
def test_a_new_run_removes_what_an_earlier_run_wrote(tmp_path):
    long = _beam(tmp_path, DYNAMIC)
    run_scene(long, tmp_path / "out", progress=False)
    assert (tmp_path / "out" / "solution_00006.vtu").exists()
    (tmp_path / "out" / "notes.txt").write_text("mine")
    short = _beam(tmp_path, DYNAMIC.replace("duration = 0.06", "duration = 0.02"))
    run_scene(short, tmp_path / "out", progress=False)
    names = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert [n for n in names if n.endswith(".vtu")] == [f"solution_0000{i}.vtu" for i in range(3)]
    assert "notes.txt" in names and "checkpoint.npz" in names


# ------------------------------------------------------------------------------ errors
def _example_dir(tmp_path: Path) -> Path:
    import importlib.util

    example = Path(__file__).resolve().parents[1] / "examples" / "cantilever_cavity"
    spec = importlib.util.spec_from_file_location("cc_make_mesh", example / "make_mesh.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--mesh-size", "8", "--out", str(tmp_path / "part.msh")])
    return example


def test_static_convergence_error_names_the_load_step(tmp_path):
    """Gravity alone at load factors 0.2 and 0.4, then 100 MPa in the cavity from 0.6 on: the
    failure is load step 3 of 5, and the message says so (issue 9: it said 1/1)."""
    text = (_example_dir(tmp_path) / "scene.toml").read_text()
    text = text.replace('element = "tet10"', 'element = "tet4"')
    text = text.replace("pressure = 2.0e4 ", "times = [0.0, 0.5, 0.6]\nvalues = [0.0, 0.0, 1.0e8] ")
    (tmp_path / "scene.toml").write_text(text)
    with pytest.raises(ConvergenceError, match=r"load step 3/5 \(load factor 0\.6\)") as info:
        run_scene(tmp_path / "scene.toml", tmp_path / "out", progress=False)
    assert "Try" in str(info.value)  # and a hint
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["status"] == "failed" and s["steps_completed"] == 2


ISSUE_MATERIAL = 'law = "corotational"\nyoungs_modulus = 285.0\npoisson_ratio = -0.999\ndensity = {rho}'
ISSUE_LOAD = '\n[[point_load]]\ngroup = "x_max"\nforce = [0.0, 0.0, -2300.0]\n'


def test_issue_linalg_scene_is_refused_as_implausible(tmp_path):
    """The issue's input (density 0.0049 kg/m^3, lighter than air) is refused with the fix."""
    scene = _beam(tmp_path, 'kind = "static"', ISSUE_MATERIAL.format(rho=0.0049), ISSUE_LOAD)
    with pytest.raises(
        SceneError, match=r"material\[0\]\.density.*0\.0049 kg/m\^3 is lighter than any solid"
    ):
        load_scene(scene)


def test_linalg_error_inside_the_solve_becomes_a_convergence_error(tmp_path, monkeypatch):
    """The issue's load case (E = 285 Pa, nu = -0.999, 2.3 kN) with the traceback it gave:
    LAPACK raising LinAlgError on the overflowing deformation gradients of a line-search trial
    (emulated here: the elastic kernels no longer raise). The solve must end with a
    ConvergenceError and a hint, or converge, but never raise LinAlgError."""
    from softquad.physics.elasticity import ElasticityTerm

    original = ElasticityTerm.evaluate
    raised = []

    def evaluate(self, inputs, order, mode, out):  # the term's entry point (fused kernels or not)
        x = inputs.x
        if not np.isfinite(x).all() or np.abs(x).max() > 1e3:  # m: far outside the part
            raised.append(order)
            raise np.linalg.LinAlgError("Eigenvalues did not converge")
        return original(self, inputs, order, mode, out)

    monkeypatch.setattr(ElasticityTerm, "evaluate", evaluate)
    scene = load_scene(_beam(tmp_path, 'kind = "static"', ISSUE_MATERIAL.format(rho=1000.0), ISSUE_LOAD))
    scene = dataclasses.replace(scene, materials=(dataclasses.replace(scene.materials[0], density=0.0049),))
    try:
        run_scene(scene, tmp_path / "out", progress=False)  # the line search backs off
    except ConvergenceError as exc:
        assert "Try" in str(exc)
    assert raised, "the emulated LAPACK failure was never reached"
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] in ("completed", "failed")


def test_temporaries_of_a_killed_run_are_removed_when_a_run_starts(tmp_path):
    """A kill during a VTU write left a stray temporary (issue 9: a `.vtu.tmp`); the next run in
    the folder removes it, and only it."""
    out = tmp_path / "out"
    out.mkdir()
    stray = [out / "solution_00003.vtu.tmp", out / ".solution_00003.partial-1f0c9a2e.vtu"]
    for p in stray:
        p.write_bytes(b"half a VTU")
    (out / "keep.tmp.txt").write_text("not ours")
    run_scene(_beam(tmp_path, 'kind = "static"'), out, progress=False)
    assert not any(p.exists() for p in stray)
    assert (out / "keep.tmp.txt").exists()
