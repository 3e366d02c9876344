"""The arms' System on a flying hub: frame loads, root reaction, mass moments, a fast LU.

ArmSystem is a softquad.system.System whose terms also contain the rotating-frame loads
(softquad.physics.frame: centrifugal, Euler, Coriolis; the hub's linear acceleration and gravity
go through BodyForceTerm as Control.frame.linear_acceleration, see softquad.quad.fem_arms).
It adds the three things the vehicle needs from the arms:

* ``root_wrench``: the wrench the arms put on the hub. Write g for the gradient of the
  unconstrained incremental potential over all full DOFs: inertia M (x1 - x0 - h v0) / h^2 plus
  every term. That is minus the net force on each node, d'Alembert included. The constrained
  solve zeroes T^T g. What is left, T_p^T g at the fixed DOFs, is the support reaction lambda
  that the hub exerts on the arms (softquad.constraints.dofmap). Internal and closed-cavity
  pressure forces sum to zero in force and in moment. So the sum of g over all nodes equals the
  sum of lambda, and so does the moment sum x_i x g_i, up to the Newton residual. The hub
  feels the opposite, about the hub-frame origin:
      F_hub = -sum_i g_i,      M_hub = -sum_i x_i x g_i.
  Rayleigh damping acts relative to the hub, as a hub-arm dashpot. It is left out of g, so the
  hub takes the dashpot's reaction as well and the total momentum is untouched. The elastic and
  pressure energies do not change under rigid motions, so their nodal forces sum to zero in
  force and moment. The wrench therefore needs only the external terms and the inertia, with no
  elastic evaluation: a cost of a few ms.
* ``inertia``: the mass moments and relative momentum of the arm nodes in the hub frame, which
  the momentum-consistent coupling needs (softquad.quad.coupling). With the scalar consistent
  mass m (M = m (x) I3) and mu = m 1:
      mass = sum mu,   s = sum mu_i x_i,   G = X^T m X,
      q = sum mu_i v_i,   h = sum_ij m_ij x_i x v_j.
  These are exact for the FE fields: with linear shape functions, int rho x (x) v dV = X^T m V.
* ``linear_solver(symmetric=False)``: MKL PARDISO for structurally symmetric matrices when
  pypardiso is installed, with the analysis reused. Measured on the 4 coarse arms (13.2k
  unknowns, loaded 2-core machine): 0.75 s per factorisation, against 4.5 s for SciPy's
  SuperLU (softquad.solvers.general_lu). Without pypardiso it falls back to SuperLU.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import numpy as np
import scipy.sparse as sp

from softquad.model.model import Model
from softquad.model.state import Control, State
from softquad.physics.elasticity import ElasticityTerm
from softquad.physics.frame import frame_load_terms
from softquad.physics.inertia import RayleighDampingTerm
from softquad.physics.pressure import CavityPressureTerm
from softquad.physics.term import Term, TermInputs
from softquad.quad.arms import ArmInertia
from softquad.quad.pardiso_lu import PardisoLU
from softquad.quad.rotation import cross
from softquad.solvers.linear import pardiso_available
from softquad.system.system import System

__all__ = ["ArmSystem", "FullGradient"]


class FullGradient:
    """An Accumulator that sums the terms' gradients over all full DOFs (no constraints)."""

    order = 1

    def __init__(self, n_dofs: int, blocks: dict[str, np.ndarray]):
        self.gradient = np.zeros(n_dofs)
        self._blocks = blocks
        self.conservative = True

    def add_energy(self, energy: float) -> None:
        return None

    def add_element_vectors(self, block: str, element_vectors: np.ndarray) -> None:
        dofs = self._blocks[block]
        self.gradient += np.bincount(
            dofs.ravel(), weights=np.asarray(element_vectors).ravel(), minlength=len(self.gradient)
        )

    def add_element_matrices(self, block: str, element_matrices: np.ndarray) -> None:
        return None

    def add_full_vector(self, gradient_full: np.ndarray) -> None:
        self.gradient += gradient_full

    def add_reduced_vector(self, gradient_reduced: np.ndarray) -> None:
        raise TypeError("FullGradient: a term added a reduced vector; only full-DOF terms can be summed")

    def add_matrix_data(self, data: np.ndarray) -> None:
        return None


class ArmSystem(System):
    """A System with the rotating-frame loads, the root wrench, the arm inertia and a fast LU."""

    def __init__(self, model: Model, extra_terms: Sequence[Term] = ()):
        super().__init__(model, extra_terms)
        self.centrifugal, self.euler_coriolis = frame_load_terms(self)
        self.terms = (*self.terms, *cast("tuple[Term, ...]", (self.centrifugal, self.euler_coriolis)))
        self.nodal_mass: sp.csr_matrix = self.centrifugal.mass
        self.node_masses = np.asarray(self.nodal_mass.sum(axis=1)).ravel()
        self._blocks = {name: dofs for t in self.terms for name, dofs in t.blocks().items()}

    # ------------------------------------------------------------------ reaction
    def full_gradient(self, inputs: TermInputs, external_only: bool = False) -> np.ndarray:
        """(n, 3): gradient of all terms at `inputs` over every node (constraints ignored);
        external_only: without elasticity and cavity pressure, whose nodal forces sum to zero
        in force and moment (their energies are invariant under rigid motions)."""
        acc = FullGradient(self.n_dofs, self._blocks)
        for t in self.terms:
            if isinstance(t, RayleighDampingTerm):
                continue
            if external_only and isinstance(t, (ElasticityTerm, CavityPressureTerm)):
                continue
            t.evaluate(inputs, 1, "exact", acc)
        return acc.gradient.reshape(-1, 3)

    def root_wrench(
        self,
        new: State,
        old: State | None,
        control: Control,
        dt: float | None,
        external_only: bool = True,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Force (N) and moment about the model origin (N m) that the bodies put on their supports
        (the hub), model frame: minus the sums of the unconstrained residual (module docstring).
        Dynamic (old and dt given): implicit Euler's inertia from old to new; static otherwise.
        external_only (default) leaves out the terms whose sums vanish identically (elasticity,
        pressure): the same wrench without an elastic evaluation. False sums every term, which
        also counts the Newton residual left at the free DOFs."""
        x = new.positions
        if old is not None and dt is not None:
            inputs = TermInputs(x, self.reduced(x), control, 1.0, dt, old.positions, old.velocities)
            g = self.full_gradient(inputs, external_only)
            g += self.nodal_mass @ (x - old.positions - dt * old.velocities) / dt**2
        else:
            g = self.full_gradient(TermInputs(x, self.reduced(x), control), external_only)
        return -g.sum(axis=0), -cross(x, g).sum(axis=0)

    def support_reactions(self, g_full: np.ndarray) -> np.ndarray:
        """lambda = T_p^T g at the fixed DOFs (N), (n_fixed_dofs,): the support reactions of a
        full residual g (n, 3), the slaves' shares of fixed masters included."""
        lam = self.dofmap.T_prescribed.T @ np.asarray(g_full).ravel()
        return lam[self.dofmap.fixed_dofs]

    # ------------------------------------------------------------------ inertia
    def inertia(self, state: State) -> ArmInertia:
        x, v = state.positions, state.velocities
        mu = self.node_masses
        mv = self.nodal_mass @ v
        return ArmInertia(
            float(mu.sum()),
            mu @ x,
            x.T @ (self.nodal_mass @ x),
            mu @ v,
            cross(x, mv).sum(axis=0),
            x.T @ mv,
        )

    def rigid_modes(self, x: np.ndarray) -> np.ndarray:
        """(3n, 6) B(x): the nodal motion of a rigid frame motion (a, alpha), a + alpha x x_i."""
        n = len(x)
        B = np.zeros((n, 3, 6))
        B[:, :, :3] = np.eye(3)
        B[:, 0, 4], B[:, 0, 5] = x[:, 2], -x[:, 1]  # alpha x x = -[x] alpha
        B[:, 1, 3], B[:, 1, 5] = -x[:, 2], x[:, 0]
        B[:, 2, 3], B[:, 2, 4] = x[:, 1], -x[:, 0]
        return B.reshape(3 * n, 6)

    def hub_coupling(self, x: np.ndarray) -> np.ndarray:
        """(n_reduced, 6) U = T^T M B(x): how a frame acceleration loads the free unknowns."""
        return np.asarray(self.dofmap.T.T @ (self.mass_full @ self.rigid_modes(x)))

    # ------------------------------------------------------------------ solver
    def linear_solver(self, backend: str | None = None, symmetric: bool = True, precision: str = "double"):
        if symmetric or not pardiso_available():
            return super().linear_solver(backend, symmetric, precision)
        if "pardiso-lu" not in self._solvers:
            from softquad._threads import configure_threads

            configure_threads(self.dofmap.n_reduced)
            a = self.assembler
            self._solvers["pardiso-lu"] = PardisoLU(a.indptr, a.indices, a.n)
        return self._solvers["pardiso-lu"]
