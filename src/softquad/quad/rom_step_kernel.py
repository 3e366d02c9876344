"""The inertia and hub-coupling part of the root wrench of one implicit ROM-arm step, compiled.

RomArms._implicit_step_reference is the reference (tests/test_quad_fast_kernels.py): with
d = a1 - a0 - h v0 the step's inertia increment per arm,

  held = -sum_k P_k(a1) d_k / h^2                              (the arms' inertia load),
  A_rel = -K^-1 sum_k P_k(a0) d_k / h^2                         (the hub's reaction, as solved),
  held -= [m A_lin + A_ang x s_old ;  s_new x A_lin + A_ang tr(G_no) - G_no^T A_ang],

with P_k the rigid rows in the hub frame (rom_coupling_kernel.rigid_rows_hub), K the locked
inertia, s the first moments and G_no the cross second moment of the new and old shapes
(rom_coupling_kernel.arm_moments at (a1, 0, a0)).
"""

from __future__ import annotations

import numba
import numpy as np

from softquad.quad.rom_coupling_kernel import _cross, arm_moments, rigid_rows_hub

__all__ = ["held_wrench"]


@numba.njit(cache=True)
def held_wrench(
    a1, a0, d, h, rows0, K, has_hub, s_old, R, o, B, L0, Leps, m, S0, flat_e, C9, G0
):  # pragma: no cover - compiled
    """(6,): the held part of the root wrench (module docstring)."""
    n_arms, r = a1.shape
    rows1 = rigid_rows_hub(a1, R, o, B, L0, Leps)
    held = np.zeros(6)
    for k in range(n_arms):
        for i in range(6):
            t = 0.0
            for c in range(r):
                t += rows1[k, i, c] * d[k, c]
            held[i] -= t / h**2
    if has_hub:
        UTd = np.zeros(6)
        for k in range(n_arms):
            for i in range(6):
                for c in range(r):
                    UTd[i] += rows0[k, i, c] * d[k, c]
        A_rel = -np.linalg.solve(K, UTd) / h**2
        s_new, G_no, _, _, _ = arm_moments(a1, np.zeros_like(a1), a0, R, o, m, S0, B, flat_e, C9, G0)
        lin, ang = A_rel[:3], A_rel[3:]
        tr = G_no[0, 0] + G_no[1, 1] + G_no[2, 2]
        held[:3] -= n_arms * m * lin + _cross(ang, s_old)
        GTa = np.dot(G_no.T, ang)
        held[3:] -= _cross(s_new, lin) + ang * tr - GTa
    return held
