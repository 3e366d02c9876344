"""One implicit Euler step of a ReducedModel as a single compiled Newton loop.

softquad.reduced.newton.minimize is the reference: this is the same algorithm, decision for
decision (convergence test, chord iterations with BFGS updates, Armijo backtracking with the
round-off acceptance, a stale-matrix retry, the undamped-step round-off stop), on the same
objective, the incremental potential of design.md in reduced coordinates,
    Phi(a) = Pi(a) + 1/(2h^2) |a - a0 - h v0|^2_{M_r} + 1/(2h) |a - a0|^2_{C_r} - f_ext . a,
and the same Newton matrix as RomArmPlant's potential: the exact tangent (elastic + pressure
stiffness) plus M_r/h^2 + C_r/h where the tangent plus M_r/h^2 is positive definite, else the
elastic tangent plus the PSD part of the pressure stiffness. What it removes is the Python
around the kernels: about ten interpreted calls per potential evaluation (newton.minimize ->
objective -> plant potential -> ReducedModel.potential -> kernel) and the NumPy small-matrix
calls of every iteration, which measured more than half of a step. The potential and tangent
are the kernels of softquad.reduced.kernels and softquad.reduced.tangent_kernels, called
from compiled code.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numba
import numpy as np

from softquad.errors import SceneError
from softquad.reduced.dense import DenseSpdFactor, _cholesky, _cholesky_solve
from softquad.reduced.kernels import fused_potential
from softquad.reduced.newton import (
    _ENERGY_ROUND_OFF,
    ReducedExitStatus,
    ReducedNewtonOptions,
    ReducedReport,
    TangentCache,
)
from softquad.reduced.tangent_kernels import elastic_tangent
from softquad.reduced.wall_polynomial import wall_stiffness

if TYPE_CHECKING:
    from softquad.reduced.online import ReducedModel

__all__ = ["compiled_implicit_euler_step"]

# Status codes of the compiled loop (ReducedExitStatus by index) and reasons for the message.
STATUS_NAMES = ("CONVERGED", "MAX_ITERATIONS", "NON_FINITE", "LINE_SEARCH_FAILED", "NOT_POSITIVE_DEFINITE")
WHY_START, WHY_MATRIX_NOT_FINITE, WHY_MATRIX_ZERO, WHY_NO_DECREASE, WHY_MAX_ITERATIONS = 1, 2, 3, 4, 5


@numba.njit(cache=True)
def _all_finite(v):  # pragma: no cover - compiled
    for x in v.ravel():  # noqa: SIM110 (a loop: numba compiles no generators)
        if not np.isfinite(x):
            return False
    return True


@numba.njit(cache=True)
def _norm(v):  # pragma: no cover - compiled
    return np.sqrt(np.dot(v, v))


@numba.njit(cache=True)
def _factor(H, floor, L, Q, lam):  # pragma: no cover - compiled
    """DenseSpdFactor(H, floor) into (L | Q, lam): returns 0 (Cholesky), 1 (eigenvalue-
    modified), -1 (H not finite), -2 (H zero)."""
    if not _all_finite(H):
        return -1
    Lc, ok = _cholesky(H)
    if ok:
        L[:, :] = Lc
        return 0
    ev, V = np.linalg.eigh(0.5 * (H + H.T))
    top = np.abs(ev).max()
    if top == 0.0:
        return -2
    for i in range(len(ev)):
        lam[i] = max(abs(ev[i]), floor * top)
    Q[:, :] = V
    return 1


@numba.njit(cache=True)
def _solve(modified, L, Q, lam, b):  # pragma: no cover - compiled
    if not modified:
        return _cholesky_solve(L, b)
    return np.dot(Q, np.dot(Q.T, b) / lam)


@numba.njit(cache=True)
def step(
    a_pred, a0, Mh, Ch, has_damping, A_const, f_ext,
    base, rows, snh_nodes, snh_G, snh_W, snh_mu, snh_lam, cor_nodes, cor_G, cor_W, cor_mu, cor_lam,
    tri, N, dxi, deta, qw, tri_scale, tri_rest,
    B, Bt, fixed_rotation, H0, T, pressures, with_pressure,
    force_scale, rtol, atol, xtol, length_scale, max_it, max_ls, armijo, contraction, floor, reuse, bfgs,
    have_cached, Fm, FL, FQ, Flam, Fmod,
):  # fmt: skip  # pragma: no cover - compiled
    """The Newton loop (module doc). The factor (Fm: matrix, FL | FQ, Flam, Fmod[0]: modified)
    is the cached one on entry (if have_cached); on return it holds the factor to cache, which
    newton.minimize puts after every accepted step (put: whether one was). Returns (a, status,
    why, iterations, residual, tolerance, energy, tangents, modified, line-search evaluations,
    history (n,), put)."""
    r = len(a_pred)
    # The working factor; (Fm, FL, FQ, Flam, Fmod) is the cache.
    Wm, WL, WQ, Wlam = Fm.copy(), FL.copy(), FQ.copy(), Flam.copy()
    rep_it = 0
    n_tan = 0
    n_mod = 0
    n_ls = 0
    hist = np.empty(max_it + 2)
    nh = 0

    def objective(x):
        E, g, ok = fused_potential(
            x, base, rows, 1, snh_nodes, snh_G, snh_W, snh_mu, snh_lam, cor_nodes, cor_G, cor_W,
            cor_mu, cor_lam, tri, N, dxi, deta, qw, tri_scale, tri_rest,
        )  # fmt: skip
        if not ok:
            E, g = np.inf, np.full(r, np.nan)
        d = x - a_pred
        Md = np.dot(Mh, d)
        E = E + 0.5 * np.dot(d, Md) - np.dot(f_ext, x)
        g = g + Md - f_ext
        if has_damping:
            du = x - a0
            Cd = np.dot(Ch, du)
            E += 0.5 * np.dot(du, Cd)
            g = g + Cd
        return E, g

    def fresh(x):
        """A fresh Newton matrix at x into the factor; returns the _factor code."""
        H = elastic_tangent(
            x, base, rows, snh_nodes, snh_G, snh_W, snh_mu, snh_lam, cor_nodes, cor_G, cor_W, cor_mu,
            cor_lam, B, Bt, fixed_rotation,
        )  # fmt: skip
        if with_pressure:
            Hp = wall_stiffness(x, pressures, H0, T)
            Hx = H + Hp
            _, ok = _cholesky(Hx + Mh)
            if ok:
                H = Hx
            else:  # keep the stiffening part of the pressure stiffness (RomArmPlant._potential)
                ev, V = np.linalg.eigh(Hp)
                H = H + np.dot(V * np.maximum(ev, 0.0), V.T)
        H = H + A_const
        code = _factor(H, floor, WL, WQ, Wlam)
        if code >= 0:
            Wm[:, :] = H
        return code

    a = a_pred.copy()
    E, g = objective(a)
    if not (np.isfinite(E) and _all_finite(g)):
        return a, 2, WHY_START, 0, 0.0, 0.0, E, n_tan, n_mod, n_ls, hist[:0], False
    tol = max(rtol * max(force_scale, _norm(g)), atol)
    have = have_cached and reuse
    modified = Fmod[0]
    put = False
    g_prev = np.inf
    E_t, g_t, alpha = E, g, 1.0
    for it in range(max_it + 1):
        gnorm = _norm(g)
        hist[nh] = gnorm
        nh += 1
        rep_it = it
        if gnorm <= tol:
            return a, 0, 0, rep_it, gnorm, tol, E, n_tan, n_mod, n_ls, hist[:nh], put
        if it == max_it:
            break
        is_fresh = False
        if not have or not reuse or gnorm > contraction * g_prev:
            code = fresh(a)
            n_tan += 1
            if code < 0:
                why = WHY_MATRIX_NOT_FINITE if code == -1 else WHY_MATRIX_ZERO
                return a, 2, why, rep_it, gnorm, tol, E, n_tan, n_mod, n_ls, hist[:nh], put
            modified = code == 1
            n_mod += int(modified)
            have = True
            is_fresh = True
        while True:
            d = -_solve(modified, WL, WQ, Wlam, g)
            slope = np.dot(g, d)
            accepted = False
            if _all_finite(d) and slope < 0:
                alpha = 1.0
                for _ in range(max_ls):
                    E_t, g_t = objective(a + alpha * d)
                    n_ls += 1
                    if np.isfinite(E_t) and _all_finite(g_t):
                        if E_t <= E + armijo * alpha * slope:
                            accepted = True
                            break
                        if -slope <= _ENERGY_ROUND_OFF * abs(E) and _norm(g_t) < gnorm:
                            accepted = True
                            break
                    alpha *= 0.5
            if accepted:
                break
            if not is_fresh:  # a stale chord matrix: retry once with the current tangent
                code = fresh(a)
                n_tan += 1
                if code < 0:
                    why = WHY_MATRIX_NOT_FINITE if code == -1 else WHY_MATRIX_ZERO
                    return a, 2, why, rep_it, gnorm, tol, E, n_tan, n_mod, n_ls, hist[:nh], put
                modified = code == 1
                n_mod += int(modified)
                is_fresh = True
                continue
            if gnorm <= 1e3 * tol:  # at the round-off level of the energy
                return a, 0, 0, rep_it, gnorm, tol, E, n_tan, n_mod, n_ls, hist[:nh], put
            status = 3 if slope < 0 else 4
            return a, status, WHY_NO_DECREASE, rep_it, gnorm, tol, E, n_tan, n_mod, n_ls, hist[:nh], put
        if reuse and bfgs and _norm(g_t) < gnorm and not modified:
            # BFGS update (newton._bfgs): kept only where it stays SPD without modification.
            s = alpha * d
            y = g_t - g
            Bs = np.dot(Wm, s)
            sy = np.dot(s, y)
            sBs = np.dot(s, Bs)
            if sy > 1e-12 * _norm(s) * _norm(y) and sBs > 0:
                Bn = Wm - np.outer(Bs, Bs) / sBs + np.outer(y, y) / sy
                Bn = 0.5 * (Bn + Bn.T)
                if _all_finite(Bn):
                    Lc, ok = _cholesky(Bn)
                    if ok:
                        WL[:, :] = Lc
                        Wm[:, :] = Bn
        if reuse:
            put = True
            Fm[:, :] = Wm
            Fmod[0] = modified
            if modified:
                FQ[:, :] = WQ
                Flam[:] = Wlam
            else:
                FL[:, :] = WL
        step_size = np.abs(d).max() if r > 0 else 0.0
        a = a + alpha * d
        E, g, g_prev = E_t, g_t, gnorm
        if step_size <= xtol * length_scale:
            res = _norm(g)
            hist[nh] = res
            nh += 1
            return a, 0, 0, it + 1, res, tol, E, n_tan, n_mod, n_ls, hist[:nh], put
    return a, 1, WHY_MAX_ITERATIONS, rep_it, hist[nh - 1], tol, E, n_tan, n_mod, n_ls, hist[:nh], put


def compiled_implicit_euler_step(
    model: ReducedModel,
    a0: np.ndarray,
    v0: np.ndarray,
    dt: float,
    pressures: np.ndarray,
    f_ext: np.ndarray,
    damping: np.ndarray | None = None,
    force_scale: float | None = None,
    options: ReducedNewtonOptions | None = None,
    cache: TangentCache | None = None,
    length_scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, ReducedReport]:
    """One converged implicit Euler step of `model` under cavity pressures (Pa) and the reduced
    load f_ext (r,): softquad.reduced.newton.implicit_euler_step with RomArmPlant's potential
    and Newton matrix, compiled (module doc). damping: C_r (r, r) or None; force_scale: default
    |f_ext| + |pressure load at a0| + |M_r v0| / dt (RomArmPlant's); options: default
    ReducedNewtonOptions() (RomArmPlant passes its DEFAULT_NEWTON: chord + BFGS); cache: the
    chord matrix kept between steps (the same TangentCache as the Python loop's). Returns
    (a1, v1, report); a failed solve is reported in report.status, not raised."""
    t0 = time.perf_counter()
    opt = options or ReducedNewtonOptions()
    if not (np.isfinite(dt) and dt > 0):
        raise SceneError(f"time step dt must be a positive number of seconds, got {dt!r}")
    r = model.r
    if force_scale is None:
        force_scale = float(
            np.linalg.norm(f_ext)
            + np.linalg.norm(model.pressure_load(a0, pressures))
            + np.linalg.norm(model.reduced_mass @ v0) / dt
        )
    a0 = np.asarray(a0, dtype=float)
    a_pred = a0 + dt * np.asarray(v0, dtype=float)
    M = model.reduced_mass
    Mh = M / dt**2
    has_damping = damping is not None
    Ch = np.asarray(damping, dtype=float) / dt if damping is not None else np.zeros((r, r))
    A_const = Mh + Ch if has_damping else Mh
    p = np.asarray(pressures, dtype=float)
    pot = model.kernel_arguments(p)
    with_pressure = model._wall_poly is not None and bool(np.any(p))
    H0, T = (model._wall_poly.H0, model._wall_poly.T) if model._wall_poly is not None else NO_POLY
    key = ("implicit_euler", dt)
    cached = cache.get(key) if (cache is not None and opt.reuse_tangent) else None
    Fm, FL, FQ, Flam, Fmod = cache_arrays(cached, r)
    out = step(  # type: ignore[call-arg]
        a_pred, a0, Mh, Ch, has_damping, A_const, np.asarray(f_ext, dtype=float), *pot,
        *model._tangent_rows, not model.exact_spine_tangent, H0, T, p, with_pressure,
        float(force_scale), *options_tuple(opt, length_scale), cached is not None, Fm, FL, FQ, Flam, Fmod,
    )  # fmt: skip
    a1, status, why, it, res, tol, E, n_tan, n_mod, n_ls, hist, put = out
    rep = make_report(status, why, it, res, tol, E, n_tan, n_mod, n_ls, hist, opt)
    if put and cache is not None:
        cache.put(make_factor(Fm, FL, FQ, Flam, bool(Fmod[0]), opt), key)
    rep.wall_s = time.perf_counter() - t0
    return a1, (a1 - a0) / dt, rep


def options_tuple(opt: ReducedNewtonOptions, length_scale: float) -> tuple:
    """The option arguments of `step` after force_scale, in order."""
    return (
        opt.rtol, opt.atol, opt.xtol, float(length_scale), opt.max_iterations, opt.max_line_search,
        opt.armijo, opt.contraction, opt.eigenvalue_floor, opt.reuse_tangent, opt.bfgs_update,
    )  # fmt: skip


def cache_arrays(cached: DenseSpdFactor | None, r: int):
    """(Fm, FL, FQ, Flam, Fmod) of `step` from a cached factor (zeros if None)."""
    Fm, FL, FQ = np.zeros((r, r)), np.zeros((r, r)), np.zeros((r, r))
    Flam = np.ones(r)
    Fmod = np.zeros(1, dtype=np.bool_)
    if cached is not None:
        Fm[:] = cached.matrix
        Fmod[0] = cached.modified
        if cached.modified:
            assert cached._Q is not None and cached._lam is not None
            FQ[:], Flam[:] = cached._Q, cached._lam
        else:
            FL[:] = cached._L
    return Fm, FL, FQ, Flam, Fmod


def make_factor(Fm, FL, FQ, Flam, modified: bool, opt: ReducedNewtonOptions) -> DenseSpdFactor:
    """A DenseSpdFactor from `step`'s factor arrays (no refactoring: the same numbers)."""
    f = DenseSpdFactor.__new__(DenseSpdFactor)
    f.n, f.matrix, f.eigenvalue_floor, f.modified = len(Fm), Fm, opt.eigenvalue_floor, modified
    f._L, f._Q, f._lam = (None, FQ, Flam) if modified else (FL, None, None)
    return f


def make_report(status, why, it, res, tol, E, n_tan, n_mod, n_ls, hist, opt) -> ReducedReport:
    rep = ReducedReport(
        status=ReducedExitStatus[STATUS_NAMES[int(status)]],
        iterations=int(it),
        residual=float(res),
        tolerance=float(tol),
        energy=float(E),
        tangent_evaluations=int(n_tan),
        modified_tangents=int(n_mod),
        line_search_evals=int(n_ls),
        history=[float(h) for h in hist],
    )
    rep.message = _message(int(why), rep, opt)
    return rep


NO_POLY = (np.zeros((1, 0, 0)), np.zeros((0, 0)))


def _message(why: int, rep, opt) -> str:
    ctx = "reduced implicit Euler step: "
    if why == 0:
        return ""
    if why == WHY_START:
        return ctx + "the start point has a non-finite energy or gradient"
    if why == WHY_MATRIX_NOT_FINITE:
        return ctx + "the reduced Newton matrix contains NaN or infinite values"
    if why == WHY_MATRIX_ZERO:
        return ctx + "the reduced Newton matrix is zero"
    if why == WHY_NO_DECREASE:
        return ctx + (
            f"no energy decrease along the Newton direction at iteration {rep.iterations} "
            f"(|g| = {rep.residual:.3e}, tolerance {rep.tolerance:.3e}); try a smaller time step or more "
            "load steps"
        )
    return ctx + (
        f"Newton did not converge in {opt.max_iterations} iterations (|g| = {rep.history[-1]:.3e}, "
        f"tolerance {rep.tolerance:.3e}); try a smaller time step or more load steps"
    )
