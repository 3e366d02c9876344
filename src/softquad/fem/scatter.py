"""Element-to-CSR scatter: add element matrices / vectors straight into the reduced system.

Uses the maps of softquad.fem.csr_map. A plain element adds K_e[r, c] at dense_pos[e, r, c];
an element touching tie slaves adds w K_e[src] at each of its pair positions, which is
T_e^T K_e T_e without forming it. No scatter mat-vec and no intermediate array. (Forming
T_e^T K_e T_e in a dense buffer first, or looking positions up through the condensation rows,
both measured about 2x slower than these two flat loops.) Vectors go through the condensation
rows, g_red[R_e] += T_e^T g_e, except for a plain element, whose entries go straight to its
reduced DOFs vdof[e] (the same additions in the same order, since its weights are 1: bit for bit
the same sums, and on the AMD EPYC machine, 2026-12-17, the coarse tet4 actuator's gradient
refill took 0.62 ms instead of 1.02, benchmarks/bench_kernels.py --case coarse4, "fused order1"
against "kernel order1" 0.60).

Elements are added one after the other in a fixed order (serial, GIL-free), so every CSR entry
receives its contributions in the same order: the values are bit-for-bit reproducible.
"""

from __future__ import annotations

from softquad.fem.kernels import HAVE_NUMBA


def _add_matrix(e, K, nd, dense_pos, tie_slot, pptr, ppos, psrc, pw, out):
    """out[CSR positions of e] += T_e^T K T_e (K: (nd, nd) element matrix in full DOFs)."""
    t = tie_slot[e]
    if t < 0:
        for r in range(nd):
            for c in range(nd):
                p = dense_pos[e, r, c]
                if p >= 0:
                    out[p] += K[r, c]
        return
    Kf = K.reshape(nd * nd)  # K is C-contiguous: src = r nd + c indexes it flat
    for k in range(pptr[t], pptr[t + 1]):
        out[ppos[k]] += pw[k] * Kf[psrc[k]]


def _add_vector(e, g, nd, rptr, rw, tie_slot, vdof, rdof, rsrc, out):
    """out[edof of e] += T_e^T g (g: (nd,) element vector in full DOFs)."""
    if tie_slot[e] < 0:  # a plain element: weights 1, straight to its reduced DOFs
        for r in range(nd):
            d = vdof[e, r]
            if d >= 0:
                out[d] += g[r]
        return
    for a in range(rptr[e * nd], rptr[e * nd + nd]):  # its condensation entries, in order
        out[rdof[a]] += rw[a] * g[rsrc[a]]


def _scatter_matrices(Ke, elements, maps, out):
    """out += sum_k T_e^T Ke[k] T_e with e = elements[k] (elements: (k,) int64; maps:
    BlockMap.arrays)."""
    dense_pos, tie_slot, pptr, ppos, psrc, pw = maps[5:11]
    nd = Ke.shape[1]
    for k in range(len(elements)):
        _add_matrix(elements[k], Ke[k], nd, dense_pos, tie_slot, pptr, ppos, psrc, pw, out)


def _scatter_vectors(ge, elements, maps, out):
    """out += sum_k T_e^T ge[k] with e = elements[k] (ge: (k, nd))."""
    rptr, rw, tie_slot, vdof, rdof, rsrc = maps[0], maps[2], maps[6], maps[11], maps[12], maps[13]
    nd = ge.shape[1]
    for k in range(len(elements)):
        _add_vector(elements[k], ge[k], nd, rptr, rw, tie_slot, vdof, rdof, rsrc, out)


if HAVE_NUMBA:  # pragma: no branch
    import numba

    _jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    _inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
    _add_matrix = _jit(_add_matrix)
    _add_vector = _inline(_add_vector)
    _scatter_matrices = _jit(_scatter_matrices)
    _scatter_vectors = _jit(_scatter_vectors)

#: Public entry points (compiled where numba is available; ReducedAssembler uses sparse
#: operators instead without numba).
add_matrix = _add_matrix
add_vector = _add_vector
scatter_matrices = _scatter_matrices
scatter_vectors = _scatter_vectors
