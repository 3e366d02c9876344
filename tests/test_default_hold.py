"""ImplicitEuler() holds the factorisation across steps by default (integrators.implicit_euler),
and so do dynamic scenes (`[solve] hold_factor`, default true), which checkpoint every
`checkpoint_every` steps (default 20) so that the held factor lives between checkpoints.

Asserted: the defaults are the documented options; the default run gives the states of the
per-step policy (NewtonOptions(), one float64 factorisation per step) to 1e-6 of the
displacement with fewer factorisations (counted, never timed); an extrapolated first iterate
that cannot be evaluated does not fail the step; the scene keys pick the policy and the
checkpoint cadence, and a resumed scene run still repeats the uninterrupted one bit for bit
(test_reliability_solve.py, with checkpoint_every = 2).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from test_reliability_solve import _beam
from test_speed3_hold import SNH, block_model, pressure, relative_difference, run

from softquad.integrators import ImplicitEuler, SofaEuler
from softquad.materials import NeoHookean
from softquad.model.model import MaterialAssignment
from softquad.model.state import State
from softquad.scene import load_scene, run_scene
from softquad.scene.run import _integrator
from softquad.scene.run_sections import CHECKPOINT_EVERY
from softquad.solvers.newton import HOLD_ACROSS_STEPS, NewtonOptions
from softquad.solvers.status import ExitStatus
from softquad.system import System


@pytest.fixture(scope="module")
def block():
    return System(block_model())


def test_the_default_holds_the_factor_with_the_acceleration_predictor():
    integ = ImplicitEuler()
    assert integ.newton == NewtonOptions(**HOLD_ACROSS_STEPS)
    assert integ.predictor == "acceleration"
    # Explicit options keep their own pairing: one factorisation per step, velocity predictor.
    per_step = ImplicitEuler(newton=NewtonOptions())
    assert per_step.newton == NewtonOptions() and per_step.predictor == "velocity"
    assert ImplicitEuler(hessian="projected").newton.hessian == "projected"
    assert ImplicitEuler(predictor="previous").predictor == "previous"


def test_the_default_gives_the_per_step_states_with_fewer_factorisations(block):
    steps = 8
    ref, ref_reports = run(block, NewtonOptions(), steps)
    held, reports = run(block, None, steps, integ=ImplicitEuler())
    assert sum(r.factorizations for r in ref_reports) >= steps
    assert sum(r.factorizations for r in reports) < steps
    assert all(r.residual <= r.tolerance for r in reports)  # the same convergence test
    assert relative_difference(held, ref, block) <= 1e-6


def test_an_extrapolated_start_that_cannot_be_evaluated_falls_back_to_the_velocity_one():
    """After a step, corrupt the acceleration predictor's history (the start velocity of the
    last step) so that the extrapolated first iterate inverts elements, where the Neo-Hookean
    energy (ln J) cannot be evaluated: the step still converges, to the state a
    velocity-predictor step reaches from the same state. (Stable Neo-Hookean is finite for
    inverted elements, so no such start is detected there; the velocity predictor shares that.)"""
    model = block_model()
    body = model.bodies[0]
    nh = NeoHookean(SNH.mu, SNH.lam)
    model = dataclasses.replace(
        model, bodies=(dataclasses.replace(body, materials=(MaterialAssignment(nh, 1000.0),)),)
    )
    block = System(model)
    integ = ImplicitEuler()
    s1, _ = integ.step(block, block.rest_state(), pressure(0, 4), 0.01)
    assert integ._last is not None
    n = block.dofmap.n_reduced
    integ._last.v_start = integ._last.v_start + 1e4 * (-1.0) ** np.arange(n)  # m/s: inverts
    u0 = block.reduced(s1.positions)
    v0 = block.reduced_velocity(s1.velocities)
    start = u0 + 0.01 * v0 + 0.01 * (v0 - integ._last.v_start)
    jmin, _ = block.min_jacobian(block.positions(start))
    assert jmin <= 0  # the extrapolated iterate is unusable
    s2, rep = integ.step(block, s1, pressure(1, 4), 0.01)
    assert rep.status is ExitStatus.CONVERGED
    copy = State(s1.positions.copy(), s1.velocities.copy(), s1.time)
    ref, rep_ref = ImplicitEuler(predictor="velocity").step(block, copy, pressure(1, 4), 0.01)
    rep_ref.raise_for_status()
    assert relative_difference(s2, ref, block) <= 1e-6


# ----------------------------------------------------------------------------- scenes
def _scene(folder: Path, solve_extra: str = "", integrator: str = "implicit_euler") -> Path:
    """test_reliability_solve's Neo-Hookean beam (100 x 10 x 10 mm, clamped at x = 0, gravity),
    30 steps of 5 ms."""
    solve = (
        f'kind = "dynamic"\ndt = 0.005\nduration = 0.15\nintegrator = "{integrator}"\n'
        f"output_every = 5\n{solve_extra}"
    )
    return _beam(folder, solve)


def test_scene_keys_pick_the_factor_policy(tmp_path):
    held = load_scene(_scene(tmp_path))
    assert held.solve.hold_factor and held.solve.checkpoint_every == CHECKPOINT_EVERY == 20
    integ = _integrator(held)
    expected = NewtonOptions(**{**HOLD_ACROSS_STEPS, "rtol": held.solve.tolerance})
    assert integ.newton == expected and integ.predictor == "acceleration"
    per_step = _integrator(load_scene(_scene(tmp_path, "hold_factor = false")))
    assert per_step.newton == NewtonOptions(rtol=held.solve.tolerance)
    assert per_step.predictor == "velocity"
    sofa = _integrator(load_scene(_scene(tmp_path, integrator="sofa")))
    assert isinstance(sofa, SofaEuler) and sofa.newton == NewtonOptions(rtol=held.solve.tolerance)
    assert load_scene(_scene(tmp_path, "checkpoint_every = 7")).solve.checkpoint_every == 7


def test_scene_runs_with_and_without_the_held_factor_agree(tmp_path, monkeypatch):
    """The same scene with hold_factor true and false: the probe histories agree to 1e-6 of
    the tip displacement, the held run factors fewer times, and checkpoints are written at
    steps 20 and at the end (30), not at every output step."""
    import softquad.simulate.checkpoint as checkpoint_module

    saved: list[int] = []
    original = checkpoint_module.Checkpoint.save

    def save(self, k, *args, **kwargs):
        saved.append(k)
        return original(self, k, *args, **kwargs)

    monkeypatch.setattr(checkpoint_module.Checkpoint, "save", save)
    factorizations: dict[str, int] = {}
    results = {}
    for name, extra in (("held", ""), ("per-step", "hold_factor = false")):
        folder = tmp_path / name
        folder.mkdir()
        count = {"n": 0}
        integ = _integrator(load_scene(_scene(folder, extra)))

        def counting(scene, integ=integ, count=count):
            step = integ.step

            def wrapped(*a, **kw):
                state, rep = step(*a, **kw)
                count["n"] += rep.factorizations
                return state, rep

            integ.step = wrapped
            return integ

        monkeypatch.setattr("softquad.scene.run._integrator", counting)
        saved.clear()
        results[name] = run_scene(folder / "scene.toml", folder / "out", progress=False)
        factorizations[name] = count["n"]
        if name == "held":
            assert saved == [20, 30]
            summary = json.loads((folder / "out" / "summary.json").read_text())
            assert summary["hold_factor"] is True
    a, b = results["held"].probe_displacements, results["per-step"].probe_displacements
    scale = np.abs(b).max()
    assert scale > 1e-5  # m: the beam sags
    assert np.abs(a - b).max() <= 1e-6 * scale
    assert factorizations["per-step"] >= 30 > factorizations["held"]
