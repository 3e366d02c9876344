"""Elimination of constrained degrees of freedom.

All constraints softquad applies are linear relations on nodal displacements u:
  fixed DOFs:            u_I = u_I^presc,
  ties (slave nodes):    u_s = sum_k w_k u_{m_k}    (coincident pairs: one master, w = 1;
                                                      points embedded in a tet: barycentric w),
so the full displacement vector is an affine map of the reduced (free) unknowns:
  u_full = T u_red + T_p u_presc.
The reduced Hessian is T^T H T and the reduced gradient T^T g. This is exact (no penalty), and
keeps the system symmetric positive definite where H is, unlike a Lagrange-multiplier saddle
point (SOFA's BilateralLagrangianConstraint) or a penalty.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from softquad.errors import SceneError


@dataclass(frozen=True)
class SlaveRelation:
    """Nodes `slaves` (k,) follow  x_s = sum_l weights[s, l] x_{masters[s, l]}  (x, y and z)."""

    slaves: np.ndarray
    masters: np.ndarray  # (k, L)
    weights: np.ndarray  # (k, L)


@dataclass(frozen=True)
class DofMap:
    n_full: int
    n_reduced: int
    T: sp.csr_matrix  # (n_full, n_reduced)
    T_prescribed: sp.csr_matrix  # (n_full, n_full): maps prescribed fixed-DOF values to u_full
    fixed_dofs: np.ndarray
    free_dofs: np.ndarray  # full indices of the reduced unknowns (in reduced order)

    def expand(self, u_red: np.ndarray, u_prescribed: np.ndarray | None = None) -> np.ndarray:
        u = self.T @ u_red
        if u_prescribed is not None:
            u = u + self.T_prescribed @ u_prescribed
        return u

    def restrict(self, g_full: np.ndarray) -> np.ndarray:
        return self.T_transposed @ g_full

    @cached_property
    def T_transposed(self) -> sp.csr_matrix:
        """T^T as CSR, made once: `T.T @ g` built a transposed view at every call (0.1 ms, nine
        times per coarse-arm step). Its rows sum in the same (ascending full-DOF) order as the
        view's column-wise product, so the reduced vectors keep their bits."""
        Tt = self.T.T.tocsr()
        Tt.sort_indices()
        return Tt

    def reduce_displacement(self, u_full: np.ndarray) -> np.ndarray:
        """The reduced unknowns of a full displacement (its free independent DOFs)."""
        return u_full[self.free_dofs]


def build_dofmap(n_nodes: int, fixed_dofs: np.ndarray, relations: list[SlaveRelation]) -> DofMap:
    n_full = 3 * n_nodes
    fixed = np.zeros(n_full, dtype=bool)
    fixed[np.asarray(fixed_dofs, dtype=np.int64)] = True

    slave_of = np.full(n_nodes, -1, dtype=np.int64)  # index into concatenated relation rows
    masters_all, weights_all = [], []
    offset = 0
    for rel in relations:
        s = np.asarray(rel.slaves, dtype=np.int64)
        if np.any(slave_of[s] >= 0) or len(np.unique(s)) != len(s):
            raise SceneError(
                "a node is constrained by two ties (it is a slave twice); remove the duplicate tie "
                "or merge the two tied bodies first"
            )
        slave_of[s] = offset + np.arange(len(s))
        masters_all.append(np.asarray(rel.masters, dtype=np.int64))
        weights_all.append(np.asarray(rel.weights, dtype=float))
        offset += len(s)
    L = max((m.shape[1] for m in masters_all), default=1)
    masters = np.full((offset, L), -1, dtype=np.int64)
    weights = np.zeros((offset, L))
    row = 0
    for m, w in zip(masters_all, weights_all, strict=True):
        masters[row : row + len(m), : m.shape[1]] = m
        weights[row : row + len(m), : m.shape[1]] = w
        row += len(m)
    is_slave = slave_of >= 0
    if np.any(is_slave[masters[masters >= 0]]):
        raise SceneError(
            "a tie's master node is itself tied to another body (chained ties); tie both bodies "
            "to the same master body instead"
        )
    slave_dof = np.repeat(is_slave, 3)
    # A fixed slave is simply fixed: its masters must then move with it, which the tie of a
    # clamped face (both bodies fixed there) satisfies.
    slave_dof &= ~fixed
    independent_free = ~fixed & ~slave_dof
    free_dofs = np.flatnonzero(independent_free)
    red_index = np.full(n_full, -1, dtype=np.int64)
    red_index[free_dofs] = np.arange(len(free_dofs))

    rows, cols, vals = [free_dofs], [np.arange(len(free_dofs))], [np.ones(len(free_dofs))]
    prow, pcol, pval = [np.flatnonzero(fixed)], [np.flatnonzero(fixed)], [np.ones(fixed.sum())]
    sdofs = np.flatnonzero(slave_dof)
    if len(sdofs):
        snode, comp = sdofs // 3, sdofs % 3
        r = slave_of[snode]
        mnodes, mw = masters[r], weights[r]  # (k, L)
        valid = mnodes >= 0
        mdofs = 3 * mnodes + comp[:, None]
        srow = np.broadcast_to(sdofs[:, None], mdofs.shape)
        mred = np.where(valid, red_index[np.where(valid, mdofs, 0)], -1)
        free_m = valid & (mred >= 0)
        rows.append(srow[free_m])
        cols.append(mred[free_m])
        vals.append(mw[free_m])
        fix_m = valid & fixed[np.where(valid, mdofs, 0)]
        prow.append(srow[fix_m])
        pcol.append(mdofs[fix_m])
        pval.append(mw[fix_m])
    T = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(n_full, len(free_dofs)),
    )
    Tp = sp.csr_matrix(
        (np.concatenate(pval), (np.concatenate(prow), np.concatenate(pcol))),
        shape=(n_full, n_full),
    )
    T.sum_duplicates()
    T.sort_indices()
    return DofMap(
        n_full=n_full,
        n_reduced=len(free_dofs),
        T=T,
        T_prescribed=Tp,
        fixed_dofs=np.flatnonzero(fixed),
        free_dofs=free_dofs,
    )
