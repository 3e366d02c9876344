"""Element-to-CSR maps of the reduced system, built once per model (NumPy, chunked).

For a block of m elements with nd DOFs each and the constraint map u_full = T u_red + ...:
  * the condensation T_e of element e: for element DOF r, the entries rptr[e nd + r] .. of
    (ridx = index into the element's sorted reduced-DOF list edof[eoff[e]:eoff[e+1]], rw =
    weight). A free DOF has one entry of weight 1, a tie slave one per master, a fixed DOF none;
  * the pattern of T^T K T: the union over elements of R_e x R_e (R_e = the element's reduced
    DOFs) -- exactly its structural pattern, since zero tie weights are dropped first;
  * where each element-matrix entry goes. A "plain" element (every DOF free with weight 1, or
    fixed) has a dense table dense_pos[e, r, c] (-1 for a fixed DOF); a "tie" element (touching
    a slave) has a list of (position, source entry r nd + c, weight w_r w_c) per pair of row
    entries, which is T_e^T K_e T_e without forming it;
  * where each element-vector entry goes: a plain element's reduced DOFs vdof[e, r] (-1 for a
    fixed DOF); for a tie element its condensation entries flattened, entry a adding
    rw[a] g_e[rsrc[a]] to reduced DOF rdof[a] (the rows above with the lookups done once).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

#: Elements per chunk while the maps are built (bounds the set-up's temporary memory).
SETUP_CHUNK = 4096


def _empty_int() -> np.ndarray:
    return np.zeros(0, np.int64)


@dataclass
class BlockMap:
    """Condensation and CSR positions of one block's elements (module docstring)."""

    n_elements: int
    dofs_per_element: int
    rptr: np.ndarray  # (m nd + 1,) int64
    ridx: np.ndarray  # int64, index into the element's reduced-DOF list
    rw: np.ndarray  # float64 weights
    eoff: np.ndarray  # (m + 1,) int64
    edof: np.ndarray  # int64 reduced DOFs of each element, sorted
    # filled by place() once the global pattern is known:
    dense_pos: np.ndarray = field(default_factory=_empty_int)  # (m, nd, nd) CSR positions of plain elements
    tie_slot: np.ndarray = field(default_factory=_empty_int)  # (m,) index into pptr of a tie element, or -1
    pptr: np.ndarray = field(default_factory=_empty_int)  # (n_tie + 1,) int64
    ppos: np.ndarray = field(default_factory=_empty_int)  # CSR position of each pair
    psrc: np.ndarray = field(default_factory=_empty_int)  # int32 source entry r nd + c
    pw: np.ndarray = field(default_factory=lambda: np.zeros(0))  # float64 weight w_r w_c
    vdof: np.ndarray = field(default_factory=_empty_int)  # (m, nd) plain elements' reduced DOFs, -1 fixed
    rdof: np.ndarray = field(default_factory=_empty_int)  # per condensation entry: its reduced DOF ...
    rsrc: np.ndarray = field(default_factory=_empty_int)  # ... and its element DOF r (int32)
    _operators: tuple | None = None  # NumPy fallback: (matrix scatter, vector scatter)

    @property
    def arrays(self) -> tuple:
        """The arrays the numba kernels take, in their order."""
        return (
            self.rptr, self.ridx, self.rw, self.eoff, self.edof, self.dense_pos, self.tie_slot, self.pptr,
            self.ppos, self.psrc, self.pw, self.vdof, self.rdof, self.rsrc,
        )  # fmt: skip

    @property
    def n_tie_elements(self) -> int:
        return len(self.pptr) - 1

    @property
    def scatter_entries(self) -> int:
        """Additions into the CSR values per refill of this block."""
        return int(np.count_nonzero(self.dense_pos >= 0) + len(self.ppos))


def condensation(dofs: np.ndarray, T: sp.csr_matrix, n: int) -> BlockMap:
    """Per element: rows of T restricted to its DOFs, and its sorted reduced-DOF list."""
    m, nd = dofs.shape
    counts = np.diff(T.indptr)[dofs].ravel()
    rptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    flat = np.repeat(dofs.ravel(), counts)
    within = np.arange(rptr[-1]) - np.repeat(rptr[:-1], counts)
    tpos = T.indptr[flat] + within
    red = T.indices[tpos].astype(np.int64)
    e_of = np.repeat(np.arange(m, dtype=np.int64), counts.reshape(m, nd).sum(axis=1))
    ukey, inverse = np.unique(e_of * n + red, return_inverse=True)
    eoff = np.searchsorted(ukey // n, np.arange(m + 1)).astype(np.int64)
    return BlockMap(
        n_elements=m,
        dofs_per_element=nd,
        rptr=rptr,
        ridx=(inverse.ravel() - eoff[e_of]).astype(np.int64),
        rw=np.ascontiguousarray(T.data[tpos], dtype=float),
        eoff=eoff,
        edof=(ukey % n).astype(np.int64),
    )


def sorted_unique(keys: np.ndarray) -> np.ndarray:
    """The distinct values of an integer array, ascending: np.unique's result by one sort and a
    mask. NumPy 2.4's np.unique takes a hash-based path for these arrays that measured 30x
    slower here (3.7 s against 0.12 s for 5.4 M int64 keys), and the pattern of a coarse tet10
    arm has 12 such calls per System."""
    s = np.sort(np.asarray(keys).ravel())
    if s.size == 0:
        return s
    keep = np.empty(s.size, dtype=bool)
    keep[0] = True
    np.not_equal(s[1:], s[:-1], out=keep[1:])
    return s[keep]


def pair_keys(bm: BlockMap, lo: int, hi: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Keys p n + q of all (R_e x R_e) pairs of elements lo..hi-1 (grouped by element, row
    major within one), and the offset of each element's group."""
    ne = np.diff(bm.eoff[lo : hi + 1])
    sq = ne * ne
    off = np.concatenate([[0], np.cumsum(sq)])
    e = np.repeat(np.arange(lo, hi), sq)
    k = np.arange(off[-1]) - np.repeat(off[:-1], sq)
    ner = ne[e - lo]
    p = bm.edof[bm.eoff[e] + k // ner]
    q = bm.edof[bm.eoff[e] + k % ner]
    return p * n + q, off


def _entry_pairs(bm: BlockMap, lo: int, hi: int):
    """All pairs (i, j) of condensation entries of the same element, elements lo..hi-1:
    (element, entry i, entry j) as indices into rptr's entry arrays."""
    nd = bm.dofs_per_element
    a0, a1 = bm.rptr[lo * nd], bm.rptr[hi * nd]
    counts = np.diff(bm.rptr[lo * nd : hi * nd + 1])
    e_of = np.repeat(np.arange(lo * nd, hi * nd) // nd, counts)
    per = np.bincount(e_of - lo, minlength=hi - lo)
    start = np.concatenate([[0], np.cumsum(per)])
    na = per[e_of - lo]
    i = np.repeat(np.arange(a1 - a0), na)
    j = start[e_of[i] - lo] + (np.arange(len(i)) - np.repeat(np.cumsum(na) - na, na))
    r_of = np.repeat(np.arange(lo * nd, hi * nd) % nd, counts)
    return e_of[i], i + a0, j + a0, r_of[i], r_of[j]


def place(bm: BlockMap, ukeys: np.ndarray, n: int) -> None:
    """Fill dense_pos / the tie pair lists of bm from the global pattern ukeys (sorted keys)."""
    m, nd = bm.n_elements, bm.dofs_per_element
    pos_type = np.int32 if len(ukeys) < 2**31 else np.int64
    counts = np.diff(bm.rptr).reshape(m, nd)
    first = np.minimum(bm.rptr[:-1], max(len(bm.rw) - 1, 0)).reshape(m, nd)
    rw = np.append(bm.rw, 1.0)  # padded so that `first` is a valid index when rw is empty
    ridx = np.append(bm.ridx, -1)
    plain = np.all((counts == 0) | ((counts == 1) & (rw[first] == 1.0)), axis=1)
    bm.dense_pos = np.full((m, nd, nd), -1, dtype=pos_type)
    bm.tie_slot = np.full(m, -1, dtype=np.int64)
    free = plain[:, None] & (counts == 1)  # the DOFs a plain element adds to directly
    vidx = np.where(free, bm.eoff[:-1, None] + ridx[first], 0)
    bm.vdof = np.where(free, np.append(bm.edof, -1)[vidx], -1).astype(np.int64)
    entry_dof = np.repeat(np.arange(m * nd, dtype=np.int64), np.diff(bm.rptr))
    bm.rdof = bm.edof[bm.eoff[entry_dof // nd] + bm.ridx]
    bm.rsrc = (entry_dof % nd).astype(np.int32)
    ties = np.flatnonzero(~plain)
    bm.tie_slot[ties] = np.arange(len(ties))
    ppos, psrc, pw, npairs = [], [], [], np.zeros(len(ties), np.int64)
    for lo in range(0, m, SETUP_CHUNK):
        hi = min(lo + SETUP_CHUNK, m)
        keys, off = pair_keys(bm, lo, hi, n)
        epos = np.searchsorted(ukeys, keys).astype(pos_type)
        ne = np.diff(bm.eoff[lo : hi + 1])
        # plain elements: a dense table in element-DOF order
        el = np.arange(lo, hi)[plain[lo:hi]]
        if len(el):
            lidx = np.where(counts[el] == 1, ridx[first[el]], -1)
            idx = (
                off[el - lo][:, None, None] + lidx[:, :, None] * ne[el - lo][:, None, None] + lidx[:, None, :]
            )
            valid = (lidx[:, :, None] >= 0) & (lidx[:, None, :] >= 0)
            bm.dense_pos[el] = np.where(valid, epos[np.where(valid, idx, 0)], -1)
        # tie elements: the pairs of their condensation entries
        e, i, j, ri, rj = _entry_pairs(bm, lo, hi)
        keep = ~plain[e]
        e, i, j, ri, rj = e[keep], i[keep], j[keep], ri[keep], rj[keep]
        ppos.append(epos[off[e - lo] + bm.ridx[i] * ne[e - lo] + bm.ridx[j]])
        psrc.append((ri * nd + rj).astype(np.int32))
        pw.append(bm.rw[i] * bm.rw[j])
        np.add.at(npairs, bm.tie_slot[e], 1)
    bm.pptr = np.concatenate([[0], np.cumsum(npairs)]).astype(np.int64)
    bm.ppos = np.concatenate(ppos) if ppos else np.zeros(0, pos_type)
    bm.psrc = np.concatenate(psrc) if psrc else np.zeros(0, np.int32)
    bm.pw = np.concatenate(pw) if pw else np.zeros(0)


def scatter_operators(bm: BlockMap, nnz: int, n: int) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """(S, R) with data += S vec(K_block), g_red += R vec(g_block): the maps as sparse matrices
    (the NumPy path)."""
    m, nd = bm.n_elements, bm.dofs_per_element
    counts = np.diff(bm.rptr)
    entry_e = np.repeat(np.arange(m * nd) // nd, counts)
    entry_r = np.repeat(np.arange(m * nd) % nd, counts)
    R = sp.csr_matrix(
        (bm.rw, (bm.edof[bm.eoff[entry_e] + bm.ridx], entry_e * nd + entry_r)), shape=(n, m * nd)
    )
    flat = bm.dense_pos.reshape(-1)
    src = np.flatnonzero(flat >= 0)
    tie_e = np.repeat(np.flatnonzero(bm.tie_slot >= 0), np.diff(bm.pptr))
    rows = np.concatenate([flat[src].astype(np.int64), bm.ppos.astype(np.int64)])
    cols = np.concatenate([src, tie_e * nd * nd + bm.psrc])
    vals = np.concatenate([np.ones(len(src)), bm.pw])
    S = sp.csr_matrix((vals, (rows, cols)), shape=(nnz, m * nd * nd))
    S.sum_duplicates()
    R.sum_duplicates()
    return S, R
