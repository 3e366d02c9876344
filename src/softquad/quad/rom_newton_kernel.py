"""The chord Newton loop of the four reduced arms as one compiled call (RomArmsNewton._solve).

softquad.quad.rom_arm_newton.RomArmsNewton._solve_reference is the reference: this is the same
loop, decision for decision (the tolerance, the round-off stop on the step, the frozen-load line
search with its round-off acceptance, the refresh on a failed line search or on a contraction
slower than `contraction`), on the same residual

  R(a) = g_int(a) + I (a - a0 - h v0) - (c + F a + V_t^T F_rotor(x_t(a)))   (stacked, 4r),

with g_int from softquad.reduced.kernels.fused_potential and the rotor loads of
RomArmOperators.tip_loads. What it removes is the Python of every iteration: four potential
calls, the stacked tip loads and the line search's NumPy calls, which measured most of a
control step. The costly tangent refresh (elastic tangent, pressure stiffness, rotor-load
Jacobian) stays in Python: the loop returns REFRESH with the iterate, the caller refreshes the
kept matrix and calls again, and the loop resumes where it stopped (it recomputes R at that
iterate, which gives the same numbers). The Newton matrix (4r x 4r, not symmetric) is inverted
once per entry (LAPACK getrf + getri through numba) and each direction is one product.
"""

from __future__ import annotations

import numba
import numpy as np

from softquad.quad.rom_coupling_kernel import tip_axis_centroid
from softquad.reduced.kernels import fused_potential

__all__ = ["CONVERGED", "REFRESH", "FAILED", "EXHAUSTED", "START_INVERTED", "newton_loop", "tip_loads"]

CONVERGED, REFRESH, FAILED, EXHAUSTED, START_INVERTED = 0, 1, 2, 3, 4


@numba.njit(cache=True)
def _norm(v):  # pragma: no cover - compiled
    return np.sqrt(np.dot(v, v))


@numba.njit(cache=True)
def tip_loads(A, thrusts, torques, xt0, Vt, pairs, load_local):  # pragma: no cover - compiled
    """(n_arms, r): RomArmOperators.tip_loads (thrust T n shared by the load nodes, drag couple
    f = w x d with w = Q I_p^-1 n), per arm."""
    n_arms, r = A.shape
    k = xt0.shape[0]
    m = load_local.shape[0]
    out = np.empty((n_arms, r))
    for arm in range(n_arms):
        xt = xt0 + np.dot(Vt, A[arm]).reshape(k, 3)
        n, mean = tip_axis_centroid(xt, pairs, load_local)
        d = np.empty((m, 3))
        for i in range(m):
            d[i] = xt[load_local[i]] - mean
        Ip = -np.dot(d.T, d)
        dd = 0.0
        for i in range(m):
            for c in range(3):
                dd += d[i, c] * d[i, c]
        for c in range(3):
            Ip[c, c] += dd
        w = torques[arm] * np.linalg.solve(Ip, n)
        F = np.zeros((k, 3))
        share = thrusts[arm] / m
        for i in range(m):
            j = load_local[i]
            F[j, 0] = share * n[0] + (w[1] * d[i, 2] - w[2] * d[i, 1])
            F[j, 1] = share * n[1] + (w[2] * d[i, 0] - w[0] * d[i, 2])
            F[j, 2] = share * n[2] + (w[0] * d[i, 1] - w[1] * d[i, 0])
        out[arm] = np.dot(F.reshape(3 * k), Vt)
    return out


@numba.njit(cache=True)
def residual(a, cs, Fs, thrusts, torques, inert, has_inert, rhs_const, pot, tip):  # pragma: no cover
    """(R (4r,), energy, ext (4r,), ok) of RomArmsNewton._residual; ok False where an arm's
    potential is not finite (an inverted element)."""
    n_arms, r = a.shape
    (base, rows, sn, sG, sW, smu, slam, cn, cG, cW, cmu, clam, tri, N, dxi, deta, qw, scales, rest) = pot
    res = np.empty(n_arms * r)
    ext = np.empty(n_arms * r)
    energy = 0.0
    tips = tip_loads(a, thrusts, torques, *tip)
    for k in range(n_arms):
        E, g, ok = fused_potential(
            a[k], base, rows, 1, sn, sG, sW, smu, slam, cn, cG, cW, cmu, clam, tri, N, dxi, deta, qw,
            scales[k], rest,
        )  # fmt: skip
        if not ok or not np.isfinite(E):
            return res, np.inf, ext, False
        ext[k * r : (k + 1) * r] = cs[k] + np.dot(Fs[k], a[k]) + tips[k]
        res[k * r : (k + 1) * r] = g
        energy += E
    if has_inert:
        d = a.ravel() - rhs_const
        Id = np.dot(inert, d)
        res += Id
        energy += 0.5 * np.dot(d, Id)
    return res - ext, energy, ext, True


@numba.njit(cache=True)
def newton_loop(
    a, slow, cs, Fs, thrusts, torques, inert, has_inert, rhs_const, pot, tip,
    rtol, tol, length_scale, contraction, passes_left, fresh,
):  # fmt: skip  # pragma: no cover - compiled
    """The loop of RomArmsNewton._solve_reference from iterate a (tol < 0: computed here from
    R(a), as there). Returns (status, a, tol, |R|, fresh, passes used, iterations)."""
    n_arms, r = a.shape
    res, energy, ext, ok = residual(a, cs, Fs, thrusts, torques, inert, has_inert, rhs_const, pot, tip)
    if not ok:
        return START_INVERTED, a, tol, np.inf, fresh, 0, 0
    if tol < 0.0:
        scale = 0.0
        for k in range(n_arms):
            scale += _norm(cs[k])
        scale += _norm(thrusts) + _norm(res)
        tol = max(rtol * scale, 1e-14)
    J = np.zeros((n_arms * r, n_arms * r))
    for k in range(n_arms):
        J[k * r : (k + 1) * r, k * r : (k + 1) * r] = slow[k] - Fs[k]
    if has_inert:
        J += inert
    Jinv = np.linalg.inv(J)  # LAPACK getrf + getri: one factorisation, cheap solves
    rn = _norm(res)
    iterations = 0
    for p in range(passes_left):
        if rn <= tol:
            return CONVERGED, a, tol, rn, fresh, p, iterations
        iterations += 1
        d = -np.dot(Jinv, res).reshape(n_arms, r)
        if np.abs(d).max() <= 1e-12 * length_scale:  # at round-off
            return CONVERGED, a + d, tol, rn, fresh, p + 1, iterations
        # the frozen-load line search (RomArmsNewton._line_search)
        slope = np.dot(res, d.ravel())
        base = energy - np.dot(ext, a.ravel())
        step = 1.0
        found = False
        for _ in range(20):
            trial = a + step * d
            res_t, e_t, ext_t, ok = residual(
                trial, cs, Fs, thrusts, torques, inert, has_inert, rhs_const, pot, tip
            )
            if ok:
                e_frozen = e_t - np.dot(ext, trial.ravel())
                smaller = _norm(res_t) < rn
                if slope < 0 and e_frozen <= base + 1e-4 * step * slope:
                    found = True
                    break
                if (slope >= 0 or -slope <= 1e-13 * abs(base)) and smaller:
                    found = True
                    break
            step *= 0.5
        if not found:
            if fresh:
                return FAILED, a, tol, rn, fresh, p + 1, iterations
            return REFRESH, a, tol, rn, True, p + 1, iterations
        a, res, energy, ext = trial, res_t, e_t, ext_t
        rn_new = _norm(res)
        if rn_new > contraction * rn and rn_new > tol:  # slow contraction: refresh
            return REFRESH, a, tol, rn_new, True, p + 1, iterations
        fresh = False
        rn = rn_new
    return EXHAUSTED, a, tol, rn, fresh, passes_left, iterations
