"""Mass matrices of tetrahedral elements from density: consistent and lumped (HRZ)."""

from __future__ import annotations

import numpy as np

from softquad.fem.kinematics import element_kinematics


def element_mass_matrices(
    points: np.ndarray, elements: np.ndarray, density: np.ndarray | float, lumped: bool = False
) -> np.ndarray:
    """Per-element mass matrices (m, 3nn, 3nn):  M_ab = int rho N_a N_b dV  times I_3.

    Integrated exactly (N_a N_b has degree 2 p; a degree 2p + 1 rule also covers the linear
    variation of det J of a curved tet10). Lumped: HRZ (Hinton-Rock-Zienkiewicz 1976) diagonal
    scaling, which conserves the total mass and keeps every entry positive for tet10, where row
    sums would give zero or negative corner masses.
    """
    nn = elements.shape[1]
    degree = 2 if nn == 4 else 5
    kin = element_kinematics(points, elements, degree=degree)
    N = kin.shape_values  # (Q, nn)
    rho = np.broadcast_to(np.asarray(density, dtype=float), (len(elements),))
    Ms = np.einsum("e,eq,qa,qb->eab", rho, kin.weights, N, N)  # scalar (m, nn, nn)
    if lumped:
        diag = np.einsum("eaa->ea", Ms)
        total = Ms.sum(axis=(1, 2))
        diag = diag * (total / diag.sum(axis=1))[:, None]
        Ms = np.einsum("ea,ab->eab", diag, np.eye(nn))
    M = np.einsum("eab,ij->eaibj", Ms, np.eye(3))
    return M.reshape(len(elements), 3 * nn, 3 * nn)
