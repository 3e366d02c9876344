"""Assembly of element matrices and vectors directly into the reduced (constrained) system.

The sparsity pattern of  H_red = T^T H T  and a linear scatter operator per block of element
matrices are computed once; each Newton iteration then only refills values:
  H_red.data = sum_b S_b @ vec(K_b),      g_red = sum_b R_b @ vec(g_b).
(Re-building a COO matrix each iteration is several times slower; see design.md.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from softquad.constraints.dofmap import DofMap


def _expanded_entries(dofs: np.ndarray, T: sp.csr_matrix):
    """For element DOFs (m, nd): reduced indices and weights of each DOF's row of T,
    padded to the largest row length L -> (m, nd, L) arrays (index -1 where empty)."""
    counts = np.diff(T.indptr)[dofs]
    L = max(int(counts.max(initial=0)), 1)
    start = T.indptr[dofs]
    lidx = np.arange(L)
    valid = lidx[None, None, :] < counts[..., None]
    pos = np.where(valid, start[..., None] + lidx, 0)
    # int64: keys a * n + b overflow int32 (SciPy's index type) beyond ~46k unknowns.
    red = np.where(valid, T.indices[pos].astype(np.int64) if T.nnz else 0, -1).astype(np.int64)
    w = np.where(valid, T.data[pos] if T.nnz else 0.0, 0.0)
    return red, w


@dataclass
class BlockScatter:
    matrix: sp.csr_matrix  # (nnz_red, m nd nd): vec(K_block) -> H_red.data
    vector: sp.csr_matrix  # (n_red, m nd):      vec(g_block) -> g_red


class ReducedAssembler:
    """Sparsity pattern of the reduced system and scatter operators of registered blocks."""

    def __init__(self, dofmap: DofMap, blocks: dict[str, np.ndarray]):
        self.dofmap = dofmap
        n = dofmap.n_reduced
        pairs = {}
        for name, dofs in blocks.items():
            pairs[name] = self._block_pairs(np.asarray(dofs, dtype=np.int64))
        # Diagonal always present, so that a block-free DOF still yields a regular pattern.
        keys = [np.arange(n, dtype=np.int64) * n + np.arange(n)]
        keys += [p[0] for p in pairs.values()]
        ukeys = np.unique(np.concatenate(keys))
        rows, cols = ukeys // n, ukeys % n
        self.n = n
        self.indptr = np.searchsorted(rows, np.arange(n + 1)).astype(np.int64)
        self.indices = cols.astype(np.int64)
        self.nnz = len(ukeys)
        self.upper = np.flatnonzero(cols >= rows)  # positions of the upper triangle (PARDISO)
        self.diagonal = np.flatnonzero(cols == rows)
        self.scatters: dict[str, BlockScatter] = {}
        for name, (k, src, w, vrow, vsrc, vw, size_m, size_v) in pairs.items():
            pos = np.searchsorted(ukeys, k)
            S = sp.csr_matrix((w, (pos, src)), shape=(self.nnz, size_m))
            R = sp.csr_matrix((vw, (vrow, vsrc)), shape=(n, size_v))
            S.sum_duplicates()
            R.sum_duplicates()
            self.scatters[name] = BlockScatter(S, R)

    def _block_pairs(self, dofs: np.ndarray):
        T = self.dofmap.T
        n = self.dofmap.n_reduced
        m, nd = dofs.shape
        red, w = _expanded_entries(dofs, T)  # (m, nd, L)
        L = red.shape[2]
        ks, srcs, ws = [], [], []
        # Elements whose DOFs each map to at most one reduced DOF (the vast majority) take the
        # cheap path; elements touching tie slaves (L > 1) are expanded pairwise.
        simple = (np.sum(red >= 0, axis=2) <= 1).all(axis=1)
        for subset, LL in ((np.flatnonzero(simple), 1), (np.flatnonzero(~simple), L)):
            if len(subset) == 0:
                continue
            if LL == 1:
                r1 = red[subset].max(axis=2)  # the single index, or -1
                w1 = w[subset].sum(axis=2)
                a = r1[:, :, None]
                b = r1[:, None, :]
                ww = w1[:, :, None] * w1[:, None, :]
                src = subset[:, None, None] * nd * nd + np.arange(nd)[:, None] * nd + np.arange(nd)[None, :]
                valid = (a >= 0) & (b >= 0)
                a, b = np.broadcast_arrays(a, b)
            else:
                rs, ws_ = red[subset], w[subset]  # (k, nd, L)
                a = rs[:, :, :, None, None]
                b = rs[:, None, None, :, :]
                ww = ws_[:, :, :, None, None] * ws_[:, None, None, :, :]
                src = (
                    subset[:, None, None, None, None] * nd * nd
                    + np.arange(nd)[None, :, None, None, None] * nd
                    + np.arange(nd)[None, None, None, :, None]
                )
                a, b, src = np.broadcast_arrays(a, b, src)
                valid = (a >= 0) & (b >= 0) & (ww != 0)
            src = np.broadcast_to(src, a.shape)
            ks.append(a[valid] * n + b[valid])
            srcs.append(src[valid])
            ws.append(np.broadcast_to(ww, a.shape)[valid])
        vvalid = red >= 0
        vsrc = np.broadcast_to((np.arange(m)[:, None] * nd + np.arange(nd))[:, :, None], red.shape)

        def cat(xs, dt):
            return np.concatenate(xs) if xs else np.zeros(0, dt)

        return (
            cat(ks, np.int64),
            cat(srcs, np.int64),
            cat(ws, float),
            red[vvalid],
            vsrc[vvalid],
            w[vvalid],
            m * nd * nd,
            m * nd,
        )

    # ------------------------------------------------------------------ use
    def matrix_data(self, name: str, element_matrices: np.ndarray) -> np.ndarray:
        return self.scatters[name].matrix @ element_matrices.reshape(-1)

    def vector(self, name: str, element_vectors: np.ndarray) -> np.ndarray:
        return self.scatters[name].vector @ element_vectors.reshape(-1)

    def csr(self, data: np.ndarray) -> sp.csr_matrix:
        A = sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
        A.has_sorted_indices = True
        return A
