"""Element-to-CSR scatter: add element matrices / vectors straight into the reduced system.

Uses the maps of softquad.fem.csr_map. A plain element adds K_e[r, c] at dense_pos[e, r, c];
an element touching tie slaves adds w K_e[src] at each of its pair positions, which is
T_e^T K_e T_e without forming it. No scatter mat-vec and no intermediate array. (Forming
T_e^T K_e T_e in a dense buffer first, or looking positions up through the condensation rows,
both measured about 2x slower than these two flat loops.) Vectors: a plain element's entries
go straight to its reduced DOFs vdof[e], a tie element's through its condensation entries,
g_red[R_e] += T_e^T g_e (the same additions in the same order as through the rows, bit for bit).

The loops are written out in each kernel that scatters (here, fem.elastic._assemble,
fem.gradient_kernels) rather than called per element: a per-element numba call that passes
arrays measured dearer than the additions (likely the reference counting of each array), and
IR-level inlining (inline="always") kept that cost. On the AMD
EPYC machine (2026-12-17) the coarse tet4 actuator's vector scatter (3802 tets, 1243 of them
tied) took 0.34 ms as a per-element call, inlined or not, and 0.12 ms written out (ad hoc).

Elements are added one after the other in a fixed order (serial, GIL-free), so every CSR entry
receives its contributions in the same order: the values are bit-for-bit reproducible.
"""

from __future__ import annotations

from softquad.fem.kernels import HAVE_NUMBA


def _scatter_matrices(Ke, elements, maps, out):
    """out += sum_k T_e^T Ke[k] T_e with e = elements[k] (elements: (k,) int64; maps:
    BlockMap.arrays): a plain element adds K[r, c] at dense_pos[e, r, c], a tie element
    w K[src] at each of its pair positions."""
    dense_pos, tie_slot, pptr, ppos, psrc, pw = maps[5:11]
    nd = Ke.shape[1]
    for k in range(len(elements)):
        e = elements[k]
        t = tie_slot[e]
        if t < 0:
            for r in range(nd):
                for c in range(nd):
                    p = dense_pos[e, r, c]
                    if p >= 0:
                        out[p] += Ke[k, r, c]
        else:
            for a in range(pptr[t], pptr[t + 1]):
                src = psrc[a]  # r nd + c
                out[ppos[a]] += pw[a] * Ke[k, src // nd, src % nd]


def _scatter_vectors(ge, elements, maps, out):
    """out += sum_k T_e^T ge[k] with e = elements[k] (ge: (k, nd)): a plain element straight
    to its reduced DOFs vdof[e], a tie element through its condensation entries."""
    rptr, rw, tie_slot, vdof, rdof, rsrc = maps[0], maps[2], maps[6], maps[11], maps[12], maps[13]
    nd = ge.shape[1]
    for k in range(len(elements)):
        e = elements[k]
        if tie_slot[e] < 0:
            for r in range(nd):
                d = vdof[e, r]
                if d >= 0:
                    out[d] += ge[k, r]
        else:
            for a in range(rptr[e * nd], rptr[e * nd + nd]):
                out[rdof[a]] += rw[a] * ge[k, rsrc[a]]


if HAVE_NUMBA:  # pragma: no branch
    import numba

    _jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    _scatter_matrices = _jit(_scatter_matrices)
    _scatter_vectors = _jit(_scatter_vectors)

#: Public entry points (compiled where numba is available; ReducedAssembler uses sparse
#: operators instead without numba).
scatter_matrices = _scatter_matrices
scatter_vectors = _scatter_vectors
