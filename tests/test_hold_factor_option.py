"""`--hold-factor` (the default) / `--no-hold-factor`: the experiments' FEM plant with the
Newton factorisation held across steps, or a fresh one at every step.

The solver side (refresh rule, invalidation, secant memory) is tested in test_speed3_hold.py;
here: the option reaches the plant, and the plant's states agree with the default policy's to
the Newton tolerance with fewer factorisations.
"""

from __future__ import annotations

import numpy as np
import pytest

from softquad.cli import _config, build_parser
from softquad.errors import SceneError
from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.config import ExperimentConfig


def test_the_flag_reaches_the_config_and_the_plant():
    args = build_parser().parse_args(["run", "periodic", "--level", "tiny", "--hold-factor"])
    config = _config(args)
    assert config.hold_factor
    plant = build_arm_plant(config)
    assert plant.integrator.newton.reuse_across_solves and plant.integrator.predictor == "acceleration"
    # The FEM plant's default since session 8; --no-hold-factor gives a factorisation per step.
    default = build_arm_plant(_config(build_parser().parse_args(["run", "periodic", "--level", "tiny"])))
    assert default.integrator.newton.reuse_across_solves and default.integrator.predictor == "acceleration"
    args = build_parser().parse_args(["run", "periodic", "--level", "tiny", "--no-hold-factor"])
    assert _config(args).hold_factor is False and not _config(args).holds_factor
    per_step = build_arm_plant(_config(args))
    assert not per_step.integrator.newton.reuse_across_solves and per_step.integrator.predictor == "velocity"
    assert not ExperimentConfig(plant="rom").holds_factor  # the reduced plant has no factorisation


def test_the_reduced_plant_refuses_it():
    with pytest.raises(SceneError, match="--hold-factor"):
        ExperimentConfig(plant="rom", hold_factor=True)


def test_held_factor_states_agree_with_the_default_to_the_tolerance():
    runs = {}
    for hold in (False, True):
        plant = build_arm_plant(ExperimentConfig(level="tiny", hold_factor=hold))
        plant.reset(plant.equilibrium())
        tips, factorizations = [], 0
        for k in range(8):  # the left pair ramping, dt = 10 ms
            p = 2.0e4 * (k + 1) / 8
            plant.step(np.array([0.0, p, 0.0, p]), 0.01)
            tips.append(plant.tip_displacements(plant.state)[0])
            factorizations += plant.last_report.factorizations
        runs[hold] = (np.array(tips), factorizations)
    (ref, f_ref), (held, f_held) = runs[False], runs[True]
    scale = np.abs(ref).max()
    assert np.abs(held - ref).max() <= 1e-6 * scale, np.abs(held - ref).max() / scale
    assert f_held < f_ref, (f_held, f_ref)


def test_factor_precision_option_reaches_the_plant():
    args = build_parser().parse_args(["run", "periodic", "--level", "tiny", "--factor-precision", "double"])
    assert _config(args).factor_precision == "double"
    assert build_arm_plant(_config(args)).integrator.newton.factor_precision == "double"
    default = _config(build_parser().parse_args(["run", "periodic", "--level", "tiny"]))
    assert build_arm_plant(default).integrator.newton.factor_precision == "single"
    with pytest.raises(SceneError, match="factor_precision"):
        ExperimentConfig(factor_precision="half")
