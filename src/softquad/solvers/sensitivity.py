"""Quasi-static sensitivity of the equilibrium to the cavity pressures.

At a static equilibrium g(u, p) = 0 (g the reduced gradient of the total potential), the
implicit function theorem gives  du/dp_c = H^-1 dV_c/du,  with H the static Hessian (exact
elastic tangent plus pressure stiffness) and dV_c/du the reduced volume gradient of cavity c
(the load of a unit pressure). The experiments use it to predict the tip between FEM steps.
"""

from __future__ import annotations

import numpy as np

from softquad.model.state import Control, State
from softquad.solvers.linear import NotPositiveDefinite


def pressure_sensitivity(sim, state: State, control: Control) -> np.ndarray | None:
    """d(full displacement)/d(p_c) for every cavity: (n_cavities, n_nodes, 3) in m/Pa.

    None if the static Hessian is not positive definite there (past a limit point).
    """
    sys_ = sim.system
    x = state.positions
    _, _, H = sys_.elastic(x, 2, project=False)
    _, _, Hp = sys_.pressure(x, control.load_factor * control.cavity_pressures, 2)
    try:
        sim.linear.factor(H + Hp)
    except NotPositiveDefinite:
        return None
    out = np.zeros((len(sys_.cavities), sys_.n_nodes, 3))
    for c, rhs in enumerate(sys_.cavity_volume_gradients(x)):
        du = sim.linear.solve(rhs)
        out[c] = sys_.dofmap.expand(du).reshape(-1, 3)
    return out
