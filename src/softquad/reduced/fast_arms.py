"""Implicit Euler steps of several arms that share one ReducedModel, in one compiled call.

Each arm is softquad.reduced.fast_step.step on its own state, pressures, load and tangent
cache, in arm order, stopping at the first arm that fails (as RomArmPlant's loop over arms
does, so a failed step leaves the later arms' caches untouched). It saves the per-arm Python
around the compiled loop (argument preparation, dispatch, reports), which at dt of a few ms is
a large part of a step. Without damping only (C_r = 0: the default arm); with damping the
plant steps the arms one by one.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numba
import numpy as np

from softquad.errors import SceneError
from softquad.reduced.fast_step import NO_POLY, cache_arrays, make_factor, make_report, options_tuple, step
from softquad.reduced.newton import ReducedNewtonOptions, ReducedReport, TangentCache

if TYPE_CHECKING:
    from softquad.reduced.online import ReducedModel

__all__ = ["compiled_implicit_euler_steps"]


@numba.njit(cache=True)
def step_arms(
    A_pred, A0, Mh, Ch, A_const, F_ext,
    base, rows, snh_nodes, snh_G, snh_W, snh_mu, snh_lam, cor_nodes, cor_G, cor_W, cor_mu, cor_lam,
    tri, N, dxi, deta, qw, TRI_SCALE, tri_rest,
    D, Dt, fixed_rotation, H0, T, P, WITH_P,
    SCALES, rtol, atol, xtol, length_scale, max_it, max_ls, armijo, contraction, floor, reuse, bfgs,
    HAVE, FM, FL, FQ, FLAM, FMOD,
):  # fmt: skip  # pragma: no cover - compiled
    """step() per arm k on row k of every upper-case array; stops after the first failure.
    Returns (A1, ints (n, 8): status, why, iterations, tangents, modified, line searches, put,
    history length; floats (n, 3): residual, tolerance, energy; history (n, max_it + 2); the
    number of arms stepped)."""
    n, r = A_pred.shape
    no_damping = n < 0  # False, typed as a run-time boolean (the single-arm call's type of step)
    A1 = A0.copy()
    ints = np.zeros((n, 8), dtype=np.int64)
    floats = np.zeros((n, 3))
    hist = np.zeros((n, max_it + 2))
    done = 0
    for k in range(n):
        out = step(
            A_pred[k], A0[k], Mh, Ch, no_damping, A_const, F_ext[k],
            base, rows, snh_nodes, snh_G, snh_W, snh_mu, snh_lam, cor_nodes, cor_G, cor_W, cor_mu, cor_lam,
            tri, N, dxi, deta, qw, TRI_SCALE[k], tri_rest,
            D, Dt, fixed_rotation, H0, T, P[k], WITH_P[k],
            SCALES[k], rtol, atol, xtol, length_scale, max_it, max_ls, armijo, contraction, floor, reuse,
            bfgs, HAVE[k], FM[k], FL[k], FQ[k], FLAM[k], FMOD[k],
        )  # fmt: skip
        a1, status, why, it, res, tol, E, n_tan, n_mod, n_ls, h, put = out
        A1[k] = a1
        ints[k, 0], ints[k, 1], ints[k, 2], ints[k, 3] = status, why, it, n_tan
        ints[k, 4], ints[k, 5], ints[k, 6], ints[k, 7] = n_mod, n_ls, put, len(h)
        floats[k, 0], floats[k, 1], floats[k, 2] = res, tol, E
        hist[k, : len(h)] = h
        done = k + 1
        if status != 0:
            break
    return A1, ints, floats, hist, done


def compiled_implicit_euler_steps(
    model: ReducedModel,
    A0: np.ndarray,
    V0: np.ndarray,
    dt: float,
    pressures: np.ndarray,
    f_ext: np.ndarray,
    force_scales: np.ndarray,
    options: ReducedNewtonOptions | None,
    caches: list[TangentCache],
    length_scale: float = 1.0,
) -> list[tuple[np.ndarray, np.ndarray, ReducedReport]]:
    """fast_step.compiled_implicit_euler_step for n arms (rows of A0, V0 (n, r), pressures
    (n, c) Pa, f_ext (n, r), force_scales (n,), one TangentCache each), no damping. Returns
    [(a1, v1, report)] for the arms stepped: all, or up to and including the first failure."""
    t0 = time.perf_counter()
    opt = options or ReducedNewtonOptions()
    if not (np.isfinite(dt) and dt > 0):
        raise SceneError(f"time step dt must be a positive number of seconds, got {dt!r}")
    A0 = np.ascontiguousarray(A0, dtype=float)
    n, r = A0.shape
    A_pred = A0 + dt * np.asarray(V0, dtype=float)
    Mh = model.reduced_mass / dt**2
    P = np.ascontiguousarray(pressures, dtype=float)
    pots = [model.kernel_arguments(p) for p in P]
    pot = pots[0]
    tri_scale = np.ascontiguousarray([q[-2] for q in pots])
    poly = model._wall_poly
    H0, T = (poly.H0, poly.T) if poly is not None else NO_POLY
    with_p = np.array([poly is not None and bool(np.any(p)) for p in P])
    key = ("implicit_euler", dt)
    cached = [c.get(key) if opt.reuse_tangent else None for c in caches]
    arrays = [cache_arrays(c, r) for c in cached]
    FM, FL, FQ, FLAM, FMOD = (np.ascontiguousarray([a[i] for a in arrays]) for i in range(5))
    A1, ints, floats, hist, done = step_arms(  # type: ignore[call-arg]
        A_pred, A0, Mh, np.zeros((r, r)), Mh, np.ascontiguousarray(f_ext, dtype=float),
        *pot[:-2], tri_scale, pot[-1], *model._tangent_rows, not model.exact_spine_tangent, H0, T, P, with_p,
        np.asarray(force_scales, dtype=float), *options_tuple(opt, length_scale),
        np.array([c is not None for c in cached]), FM, FL, FQ, FLAM, FMOD,
    )  # fmt: skip
    out = []
    for k in range(done):
        st, why, it, n_tan, n_mod, n_ls, put, nh = ints[k]
        res, tol, E = floats[k]
        rep = make_report(st, why, it, res, tol, E, n_tan, n_mod, n_ls, hist[k, :nh], opt)
        if put:
            caches[k].put(make_factor(FM[k], FL[k], FQ[k], FLAM[k], bool(FMOD[k, 0]), opt), key)
        rep.wall_s = time.perf_counter() - t0
        out.append((A1[k], (A1[k] - A0[k]) / dt, rep))
    return out
