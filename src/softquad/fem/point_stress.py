"""Energy density psi and PK1 stress P at one integration point, for every material law: the
one implementation the element kernels share (the gradient-only ones, fem.gradient_kernels, and
the Hessian ones through law_kernels._point).

Each law mirrors softquad.materials (the reference, which the tests compare against). F and P
are 9-tuples in row-major order (F[i, j] = F[3 i + j]). Why tuples: per-point calls that take
arrays measured dearer than their arithmetic (likely numba's reference counting of each array
argument, which also keeps LLVM from inlining them); on tuples of floats the functions compile
to register code that LLVM can inline into the element loop. On the AMD EPYC machine
(2026-12-17), together with the written-out scatter (fem.scatter), that took the coarse tet4
actuator's gradient refill (3802 Stable Neo-Hookean tets) from 1.07 to 0.40 ms and the paper
spine's (7787 corotational tets) from 5.41 to 1.38 ms (benchmarks/bench_kernels.py --case
coarse4 / paper4, "fused order1").

The corotational law needs only the rotation R of the polar decomposition F = R S, from
Higham's scaled Newton iteration (polar). Where it does not serve (an inverted F, or no
convergence) corotational() returns ok = False and the caller uses the SVD form
(law_kernels.corotational_svd).

Law codes: SNH Stable Neo-Hookean, NH Neo-Hookean, COROT corotational, LINEAR small strain.
"""

from __future__ import annotations

import math

from softquad.fem.kernels import HAVE_NUMBA

__all__ = ["COROT", "LINEAR", "NH", "SNH", "cofactor", "corotational", "energy_stress", "polar"]

SNH, NH, COROT, LINEAR = 0, 1, 2, 3
#: Polar iterations before the corotational energy / stress fall back to the SVD.
MAX_POLAR_ITERATIONS = 20
#: A polar step below this (Frobenius) leaves an error of about its square: round-off.
POLAR_STEP_TOL = 1e-9


def cofactor(F):
    """cof F (d det F / dF) and det F (the same expressions as law_kernels._det_cof)."""
    c0 = F[4] * F[8] - F[5] * F[7]
    c1 = F[5] * F[6] - F[3] * F[8]
    c2 = F[3] * F[7] - F[4] * F[6]
    c3 = F[2] * F[7] - F[1] * F[8]
    c4 = F[0] * F[8] - F[2] * F[6]
    c5 = F[1] * F[6] - F[0] * F[7]
    c6 = F[1] * F[5] - F[2] * F[4]
    c7 = F[2] * F[3] - F[0] * F[5]
    c8 = F[0] * F[4] - F[1] * F[3]
    return (c0, c1, c2, c3, c4, c5, c6, c7, c8), F[0] * c0 + F[1] * c1 + F[2] * c2


def _sum_sq(F):
    s = 0.0
    for k in range(9):
        s += F[k] * F[k]
    return s


def _plus(a, A, c, C):
    """a A + c C elementwise (9-tuples)."""
    return (
        a * A[0] + c * C[0], a * A[1] + c * C[1], a * A[2] + c * C[2],
        a * A[3] + c * C[3], a * A[4] + c * C[4], a * A[5] + c * C[5],
        a * A[6] + c * C[6], a * A[7] + c * C[7], a * A[8] + c * C[8],
    )  # fmt: skip


def energy_stress(code, mu, lam, F):
    """(psi, P) of the laws without a rotation: SNH, NH (infinite energy and NaN stress where
    det F <= 0) and LINEAR."""
    if code == SNH:
        Cof, J = cofactor(F)
        kap = lam + mu
        alpha = 1.0 + mu / kap
        c = kap * (J - alpha)
        return 0.5 * (mu * (_sum_sq(F) - 3.0) + kap * (J - alpha) ** 2), _plus(mu, F, c, Cof)
    if code == NH:
        Cof, J = cofactor(F)
        if not J > 0.0:
            nan = math.nan
            return math.inf, (nan, nan, nan, nan, nan, nan, nan, nan, nan)
        lnj = math.log(J)
        c = (lam * lnj - mu) / J
        return 0.5 * mu * (_sum_sq(F) - 3.0) - mu * lnj + 0.5 * lam * lnj * lnj, _plus(mu, F, c, Cof)
    # LINEAR: eps = sym(F) - I
    tr = F[0] + F[4] + F[8] - 3.0
    e0, e4, e8 = F[0] - 1.0, F[4] - 1.0, F[8] - 1.0  # 0.5 (F_ii + F_ii) - 1, exactly
    e1, e2, e5 = 0.5 * (F[1] + F[3]), 0.5 * (F[2] + F[6]), 0.5 * (F[5] + F[7])
    e3, e6, e7 = 0.5 * (F[3] + F[1]), 0.5 * (F[6] + F[2]), 0.5 * (F[7] + F[5])
    ee = 0.0
    for e in (e0, e1, e2, e3, e4, e5, e6, e7, e8):  # row-major, as law_kernels sums them
        ee += e * e
    m2, lt = 2.0 * mu, lam * tr
    P = (
        m2 * e0 + lt, m2 * e1 + 0.0, m2 * e2 + 0.0,
        m2 * e3 + 0.0, m2 * e4 + lt, m2 * e5 + 0.0,
        m2 * e6 + 0.0, m2 * e7 + 0.0, m2 * e8 + lt,
    )  # fmt: skip
    return mu * ee + 0.5 * lam * tr * tr, P


def polar(F):
    """(ok, R): the rotation of the polar decomposition F = R S by Higham's scaled Newton
    iteration X <- (z X + X^-T / z) / 2, z = det(X)^(-1/3) (Higham, Functions of Matrices,
    2008, sec. 8.6), quadratically convergent: the same R as U V^T of the rotation-variant SVD,
    at a fraction of the cost. ok = False where det F <= 0 or it does not converge in
    MAX_POLAR_ITERATIONS."""
    T, det = cofactor(F)
    R = F
    for _ in range(MAX_POLAR_ITERATIONS):
        if not det > 0.0:
            return False, R
        # The scaling speeds up the first steps of a far-from-orthogonal X; near det X = 1 it
        # is about 1 and costs a pow, so the plain Newton step is taken there.
        z = 1.0 if abs(det - 1.0) < 0.05 else det ** (-1.0 / 3.0)
        zi = 1.0 / (z * det)  # X^-T / z = cof(X) / (z det X)
        new = (
            0.5 * (z * R[0] + zi * T[0]), 0.5 * (z * R[1] + zi * T[1]), 0.5 * (z * R[2] + zi * T[2]),
            0.5 * (z * R[3] + zi * T[3]), 0.5 * (z * R[4] + zi * T[4]), 0.5 * (z * R[5] + zi * T[5]),
            0.5 * (z * R[6] + zi * T[6]), 0.5 * (z * R[7] + zi * T[7]), 0.5 * (z * R[8] + zi * T[8]),
        )  # fmt: skip
        step = 0.0
        for k in range(9):
            step += (new[k] - R[k]) ** 2
        R = new
        if step <= POLAR_STEP_TOL * POLAR_STEP_TOL:
            return True, R
        T, det = cofactor(R)
    return False, R


def corotational(mu, lam, F):
    """(ok, psi, P) of the corotational law (materials.corotational) from the polar rotation R:
    psi = mu |F - R|^2 + lam/2 tr(R^T F - I)^2, P = 2 mu (F - R) + lam tr(R^T F - I) R, with
    D = F - R formed first so that small strains keep their relative accuracy
    (tr(R^T F) - 3 = R : D since R : R = 3). ok = False where polar() does not serve."""
    ok, R = polar(F)
    if not ok:
        return False, 0.0, F
    dd = 0.0
    rd = 0.0
    for k in range(9):
        d = F[k] - R[k]
        dd += d * d
        rd += R[k] * d
    c = lam * rd
    P = (
        2.0 * mu * (F[0] - R[0]) + c * R[0], 2.0 * mu * (F[1] - R[1]) + c * R[1],
        2.0 * mu * (F[2] - R[2]) + c * R[2], 2.0 * mu * (F[3] - R[3]) + c * R[3],
        2.0 * mu * (F[4] - R[4]) + c * R[4], 2.0 * mu * (F[5] - R[5]) + c * R[5],
        2.0 * mu * (F[6] - R[6]) + c * R[6], 2.0 * mu * (F[7] - R[7]) + c * R[7],
        2.0 * mu * (F[8] - R[8]) + c * R[8],
    )  # fmt: skip
    return True, mu * dd + 0.5 * lam * rd * rd, P


if HAVE_NUMBA:  # pragma: no branch
    import numba

    _jit = numba.njit(cache=True, error_model="numpy")
    cofactor = _jit(cofactor)
    _sum_sq = _jit(_sum_sq)
    _plus = _jit(_plus)
    energy_stress = _jit(energy_stress)
    polar = _jit(polar)
    corotational = _jit(corotational)
