"""QuasiStaticArmPlant with update_every = 1 is the FEM plant stepped at every control step.

The PI experiment's reference run (the FEM at the controller's rate, `--pi-fem-dt` at or
below the control step) goes through this plant with update_every = 1: it must give exactly
the FEM plant's states and observations, and must not pay for the tip sensitivity (a static
Hessian factorisation per step) that only the prediction between FEM steps uses.
"""

from __future__ import annotations

import numpy as np

from softquad.experiments.arm_plant import build_arm_plant
from softquad.experiments.config import ExperimentConfig
from softquad.plants.quasi_static import QuasiStaticArmPlant


def test_update_every_one_is_the_fem_plant_and_skips_the_sensitivity(monkeypatch):
    cfg = ExperimentConfig(level="tiny")
    direct = build_arm_plant(cfg)
    wrapped_fem = build_arm_plant(cfg)
    g = direct.equilibrium(load_steps=2)
    for p in (direct, wrapped_fem):
        p.reset(g)
    calls = []
    monkeypatch.setattr(
        type(wrapped_fem), "tip_pressure_sensitivity", lambda self, *a, **k: calls.append(1) or None
    )
    qs = QuasiStaticArmPlant(wrapped_fem, 1)
    dt = 0.05
    for k in range(4):
        p = np.array([0.0, 8e3, 0.0, 8e3]) * (k + 1) / 4
        o_direct = direct.step(p, dt)
        o_qs = qs.step(p, dt)
        np.testing.assert_array_equal(o_qs.tip_positions_m, o_direct.tip_positions_m)
        np.testing.assert_array_equal(o_qs.cavity_pressures_pa, o_direct.cavity_pressures_pa)
        assert o_qs.time_s == o_direct.time_s
    np.testing.assert_array_equal(wrapped_fem.state.positions, direct.state.positions)
    assert calls == []  # no sensitivity solve at update_every = 1
    # ... while update_every > 1 asks for it at every FEM state (it predicts in between).
    QuasiStaticArmPlant(wrapped_fem, 3)
    assert calls == [1]
