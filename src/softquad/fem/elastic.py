"""Elastic element kernels for every material law: energies, gradients and Hessians.

  E_e = sum_q W psi(F_q),   g_e[a] = sum_q W P G_a,   K_e[a, b] = sum_q W G_a . dP/dF . G_b,
F_q = sum_a x_a (x) G_a (softquad.fem.kinematics). Per integration point the laws come from
softquad.fem.law_kernels (closed forms, or the analytic eigensystem for the corotational law
and for the PSD projection). Two entry points:

* element_values(law, x, kin, order, project, elements=None): per-element arrays (for
  hyper-reduction and tests);
* assemble_elastic(assembler, block, law, x, kin, order, project, out_grad, out_hess): fused
  with the condensation into the reduced CSR arrays (softquad.fem.scatter); each element's
  Hessian lives only in a per-thread buffer.

The NumPy path (softquad.materials + fem.kinematics) is the reference and the fallback: it
serves any law without a kernel and every law when numba is absent (SOFTQUAD_NO_NUMBA=1).
"""

from __future__ import annotations

import functools

import numpy as np

from softquad.errors import SoftquadError
from softquad.fem import law_kernels as lk
from softquad.fem.gradient_kernels import gradients as _gradients
from softquad.fem.kernels import HAVE_NUMBA, literally
from softquad.fem.kinematics import (
    ElementKinematics,
    deformation_gradients,
    element_hessians,
    nodal_forces,
)


def law_code(law) -> int | None:
    """Kernel code of a law (softquad.fem.law_kernels), None for laws without a kernel."""
    from softquad.materials import Corotational, LinearElastic, NeoHookean, StableNeoHookean

    return {
        StableNeoHookean: lk.SNH,
        NeoHookean: lk.NH,
        Corotational: lk.COROT,
        LinearElastic: lk.LINEAR,
    }.get(type(law))


def _element(code, mu, lam, x, nodes, G, W, e, order, project, K, g, F, P, sc):
    """Energy of element e; its gradient into g (nn, 3) and Hessian into K (nd, nd)."""
    literally(code)
    literally(order)
    literally(project)
    nn = nodes.shape[1]
    nd = 3 * nn
    if order >= 2:
        for r in range(nd):
            for c in range(nd):
                K[r, c] = 0.0
    if order >= 1:
        for a in range(nn):
            for i in range(3):
                g[a, i] = 0.0
    energy = 0.0
    for q in range(G.shape[1]):
        w = W[e, q]
        Gq = G[e, q]
        for i in range(3):
            for j in range(3):
                s = 0.0
                for a in range(nn):
                    s += x[nodes[e, a], i] * Gq[a, j]
                F[i, j] = s
        energy += lk.point(code, mu, lam, F, Gq, w, nn, order, project, P, K, sc)
        if order >= 1:
            for a in range(nn):
                for i in range(3):
                    g[a, i] += w * (P[i, 0] * Gq[a, 0] + P[i, 1] * Gq[a, 1] + P[i, 2] * Gq[a, 2])
    if order >= 2:  # the point kernels fill the upper block triangle: mirror it (exactly)
        for r in range(nd):
            for c in range(r + 1, nd):
                K[c, r] = K[r, c]
    return energy


def _values(code, order, project, mu, lam, x, nodes, G, W, elements, E, g, K):
    literally(code)
    literally(order)
    literally(project)
    nn = nodes.shape[1]
    sc = lk.make_scratch(nn)
    F = np.empty((3, 3))
    P = np.empty((3, 3))
    gd = np.empty((nn, 3))
    Kd = np.empty((3 * nn, 3 * nn))
    for k in range(len(elements)):
        gk = g[k] if order >= 1 else gd
        Kk = K[k] if order >= 2 else Kd
        E[k] = _element(code, mu, lam, x, nodes, G, W, elements[k], order, project, Kk, gk, F, P, sc)


def _assemble(code, order, project, mu, lam, x, nodes, G, W, maps, E, grad, hess):
    """Element by element, in mesh order: the element matrix lives in one buffer. maps: the
    block's arrays (BlockMap.arrays)."""
    rptr, _, rw, _, _, dense_pos, tie_slot, pptr, ppos, psrc, pw, vdof, rdof, rsrc = maps
    literally(code)
    literally(order)
    literally(project)
    nn = nodes.shape[1]
    nd = 3 * nn
    sc = lk.make_scratch(nn)
    F = np.empty((3, 3))
    P = np.empty((3, 3))
    g = np.empty((nn, 3))
    K = np.empty((nd, nd))
    Kf = K.reshape(nd * nd)
    gf = g.reshape(nd)
    # The scatters of fem.scatter written out (its docstring says why).
    for e in range(nodes.shape[0]):
        E[e] = _element(code, mu, lam, x, nodes, G, W, e, order, project, K, g, F, P, sc)
        t = tie_slot[e]
        if order >= 1 and t < 0:
            for r in range(nd):
                d = vdof[e, r]
                if d >= 0:
                    grad[d] += gf[r]
        elif order >= 1:
            for a in range(rptr[e * nd], rptr[e * nd + nd]):
                grad[rdof[a]] += rw[a] * gf[rsrc[a]]
        if order >= 2 and t < 0:
            for r in range(nd):
                for c in range(nd):
                    p = dense_pos[e, r, c]
                    if p >= 0:
                        hess[p] += K[r, c]
        elif order >= 2:
            for k in range(pptr[t], pptr[t + 1]):
                hess[ppos[k]] += pw[k] * Kf[psrc[k]]


def _variant(code: int, order: int, project: bool) -> tuple[int, int, int]:
    """Canonical (code, order, project): projection matters only for Hessians, and the linear
    law's tangent is PSD already (materials.linear)."""
    return code, int(order), int(bool(project) and order >= 2 and code != lk.LINEAR)


@functools.cache
def _entries(code: int, order: int, project: int):
    """Jitted entry points of one variant, with the literals as closure constants. (Calling a
    literal-dispatch function from Python re-resolves the literals on every call, measured at
    tens of ms; a closure over ints is compiled once and disk-cached per variant.)"""
    CODE, ORDER, PROJECT = code, order, project
    if order <= 1:  # energies and gradients: the gradient-only kernels (fem.gradient_kernels)
        # (Only the ints are closure variables: a closure over arrays or dispatchers is not
        # found in numba's disk cache again, and recompiled in every process.)

        def values(mu, lam, x, nodes, G, W, elements, E, g, K):
            none = np.zeros(0, np.int64)
            _gradients(CODE, ORDER, False, mu, lam, x, nodes, G, W, elements, E, g,
                       none, np.zeros(0), none, np.zeros((0, 0), np.int64), none, np.zeros(0, np.int32),
                       np.zeros(0))  # fmt: skip

        def assemble(mu, lam, x, nodes, G, W, maps, E, grad, hess):
            rptr, rw, tie_slot, vdof, rdof, rsrc = maps[0], maps[2], maps[6], maps[11], maps[12], maps[13]
            _gradients(CODE, ORDER, True, mu, lam, x, nodes, G, W, np.zeros(0, np.int64), E,
                       np.zeros((0, 0, 3)), rptr, rw, tie_slot, vdof, rdof, rsrc, grad)  # fmt: skip

    else:

        def values(mu, lam, x, nodes, G, W, elements, E, g, K):
            _values(CODE, ORDER, PROJECT, mu, lam, x, nodes, G, W, elements, E, g, K)

        def assemble(mu, lam, x, nodes, G, W, maps, E, grad, hess):
            _assemble(CODE, ORDER, PROJECT, mu, lam, x, nodes, G, W, maps, E, grad, hess)

    jit = numba.njit(cache=True, nogil=True)
    return jit(values), jit(assemble)


if HAVE_NUMBA:  # pragma: no branch
    import numba

    # Serial and GIL-free: on the 2-core target one numba thread measured fastest, and a caller
    # may still run independent blocks (arms) in threads. Mesh order keeps memory access local,
    # and a fixed order makes every sum bit-for-bit reproducible.
    _jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    _element = numba.njit(cache=True, error_model="numpy")(_element)
    _values = _jit(_values)
    _assemble = _jit(_assemble)


def _kernel_arrays(x, kin: ElementKinematics):
    return (
        np.ascontiguousarray(x, dtype=float),
        np.ascontiguousarray(kin.nodes, dtype=np.int64),
        np.ascontiguousarray(kin.grads, dtype=float),
        np.ascontiguousarray(kin.weights, dtype=float),
    )


def _law_params(law) -> tuple[float, float]:
    return float(law.mu), float(law.lam)


def element_values_numpy(
    law, x: np.ndarray, kin: ElementKinematics, order: int, project: bool, elements=None
):
    """The reference: softquad.materials law + fem.kinematics (NumPy)."""
    if elements is not None:
        el = np.asarray(elements, np.int64)
        kin = ElementKinematics(kin.nodes[el], kin.grads[el], kin.weights[el], kin.shape_values)
    F = deformation_gradients(x, kin)
    m, Q = F.shape[:2]
    psi, P, C = law.terms(F.reshape(-1, 3, 3), order, project)
    E = np.sum(psi.reshape(m, Q) * kin.weights, axis=1)
    g = nodal_forces(P.reshape(m, Q, 3, 3), kin) if order >= 1 else None
    K = element_hessians(C.reshape(m, Q, 9, 9), kin) if order >= 2 else None
    return E, g, K


def element_values(
    law, x: np.ndarray, kin: ElementKinematics, order: int, project: bool = False, elements=None
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Per-element energies (k,) [J], gradients (k, nn, 3) [N] and Hessians (k, 3nn, 3nn)
    [N/m] of the elements `elements` (default: all), up to `order`; the Hessian is the exact
    one, or the PSD projection per integration point with `project` (Smith et al. 2018)."""
    code = law_code(law)
    if not HAVE_NUMBA or code is None:
        return element_values_numpy(law, x, kin, order, project, elements)
    el = np.arange(kin.n_elements) if elements is None else np.asarray(elements)
    el = np.ascontiguousarray(el, dtype=np.int64)
    if el.size and (el.min() < 0 or el.max() >= kin.n_elements):
        raise SoftquadError(f"element indices must lie in [0, {kin.n_elements}), got {el.min()}..{el.max()}")
    k, nn = len(el), kin.nodes_per_element
    E = np.empty(k)
    g = np.empty((k, nn, 3)) if order >= 1 else np.empty((0, nn, 3))
    K = np.empty((k, 3 * nn, 3 * nn)) if order >= 2 else np.empty((0, 3 * nn, 3 * nn))
    mu, lam = _law_params(law)
    values, _ = _entries(*_variant(code, order, project))
    values(mu, lam, *_kernel_arrays(x, kin), el, E, g, K)
    return E, (g if order >= 1 else None), (K if order >= 2 else None)


def assemble_elastic(assembler, name: str, law, x, kin: ElementKinematics, order: int, project: bool,
                     out_grad, out_hess) -> float:  # fmt: skip
    """Energy of block `name`; adds its reduced gradient / Hessian values (order 1 / 2) to
    out_grad (n_red,) / out_hess (nnz,). See ReducedAssembler.assemble_block."""
    code = law_code(law)
    if not HAVE_NUMBA or code is None:
        E, g, K = element_values_numpy(law, x, kin, order, project)
        if order >= 1:
            assembler.add_element_vectors(name, g, out_grad)
        if order >= 2:
            assembler.add_element_matrices(name, K, out_hess)
        return float(np.sum(E))
    bm = assembler.block(name)
    E = np.empty(kin.n_elements)
    mu, lam = _law_params(law)
    grad = out_grad if order >= 1 else np.zeros(0)
    hess = out_hess if order >= 2 else np.zeros(0)
    _, assemble = _entries(*_variant(code, order, project))
    x, nodes, G, W = _kernel_arrays(x, kin)
    assemble(mu, lam, x, nodes, G, W, bm.arrays, E, grad, hess)
    return float(np.sum(E))  # summed after the kernel, in a fixed order


def law_kernel_available(law) -> bool:
    """Whether `law` is served by a numba kernel (else the NumPy reference path is used)."""
    return HAVE_NUMBA and law_code(law) is not None
