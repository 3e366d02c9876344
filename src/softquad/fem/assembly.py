"""Assembly of element matrices and vectors directly into the reduced (constrained) system.

The reduced Hessian is H_red = T^T H T (u_full = T u_red + ..., softquad.constraints.dofmap).
Built once per model: for every block of elements, each element's condensation T_e (its rows
of T) and reduced-DOF list R_e, and the CSR pattern of H_red as the union over elements of
R_e x R_e (plus the diagonal): exactly the structural pattern of T^T K T, zero tie weights
dropped. Each Newton iteration then only adds values (softquad.fem.scatter):
  H_red.data[pos_e] += T_e^T K_e T_e,      g_red[R_e] += T_e^T g_e
with no scatter mat-vec. (Re-building a COO matrix every iteration is several times slower;
design.md.) Without numba (SOFTQUAD_NO_NUMBA=1) the same maps drive sparse scatter operators.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from softquad.constraints.dofmap import DofMap
from softquad.errors import SoftquadError
from softquad.fem import scatter
from softquad.fem.csr_map import (
    SETUP_CHUNK,
    BlockMap,
    condensation,
    pair_keys,
    place,
    scatter_operators,
    sorted_unique,
)
from softquad.fem.kernels import HAVE_NUMBA

__all__ = ["BlockMap", "ReducedAssembler", "scatter_operators"]


class ReducedAssembler:
    """Sparsity pattern of the reduced system and element-to-CSR maps of registered blocks."""

    def __init__(self, dofmap: DofMap, blocks: dict[str, np.ndarray]):
        self.dofmap = dofmap
        n = dofmap.n_reduced
        T = dofmap.T.tocsr(copy=True)
        T.eliminate_zeros()  # a zero tie weight couples nothing: keep it out of the pattern
        T.sort_indices()
        self.maps: dict[str, BlockMap] = {}
        # Diagonal always present, so that a block-free DOF still yields a regular pattern.
        keys = [np.arange(n, dtype=np.int64) * (n + 1)]
        for name, dofs in blocks.items():
            dofs = np.ascontiguousarray(dofs, dtype=np.int64)
            if dofs.ndim != 2:
                raise SoftquadError(f"block {name!r}: element DOFs must be a (m, nd) array, got {dofs.shape}")
            bm = condensation(dofs, T, n)
            self.maps[name] = bm
            for lo in range(0, bm.n_elements, SETUP_CHUNK):
                keys.append(sorted_unique(pair_keys(bm, lo, min(lo + SETUP_CHUNK, bm.n_elements), n)[0]))
        ukeys = sorted_unique(np.concatenate(keys))
        del keys
        rows, cols = ukeys // n, ukeys % n
        self.n = n
        self.indptr = np.searchsorted(rows, np.arange(n + 1)).astype(np.int64)
        self.indices = cols.astype(np.int64)
        self.nnz = len(ukeys)
        self.upper = np.flatnonzero(cols >= rows)  # positions of the upper triangle (PARDISO)
        self.diagonal = np.flatnonzero(cols == rows)
        for bm in self.maps.values():
            place(bm, ukeys, n)

    # ------------------------------------------------------------------ checks
    def block(self, name: str) -> BlockMap:
        try:
            return self.maps[name]
        except KeyError:
            raise SoftquadError(
                f"no element block named {name!r} was registered with the assembler; "
                f"registered: {sorted(self.maps)}"
            ) from None

    def _check(self, name: str, values: np.ndarray, per_element: int, what: str, elements) -> BlockMap:
        bm = self.block(name)
        m = bm.n_elements if elements is None else len(elements)
        if values.size != m * per_element:
            raise SoftquadError(
                f"block {name!r}: expected {what} for {m} elements of {bm.dofs_per_element} DOFs, "
                f"got an array of shape {values.shape}"
            )
        return bm

    # ------------------------------------------------------------------ adding values
    def add_element_matrices(
        self,
        name: str,
        element_matrices: np.ndarray,
        out_data: np.ndarray,
        elements: np.ndarray | None = None,
    ) -> None:
        """out_data (nnz,) += the reduced element matrices (m, nd, nd) of block `name` (or of
        its elements `elements` only, for hyper-reduction)."""
        nd = self.block(name).dofs_per_element
        bm = self._check(name, element_matrices, nd * nd, "(m, nd, nd) matrices", elements)
        K = np.ascontiguousarray(element_matrices, dtype=float).reshape(-1, nd, nd)
        if not HAVE_NUMBA:
            S, _ = self._operators(bm)
            if elements is not None:
                S = S[:, _entry_columns(elements, nd * nd)]
            out_data += S @ K.reshape(-1)
            return
        el = _element_ids(bm, elements)
        scatter.scatter_matrices(K, el, bm.arrays, out_data)

    def add_element_vectors(
        self, name: str, element_vectors: np.ndarray, out_grad: np.ndarray, elements: np.ndarray | None = None
    ) -> None:
        """out_grad (n_red,) += T^T of the element vectors (m, nn, 3) or (m, nd) of `name`."""
        nd = self.block(name).dofs_per_element
        bm = self._check(name, element_vectors, nd, "(m, nd) vectors", elements)
        g = np.ascontiguousarray(element_vectors, dtype=float).reshape(-1, nd)
        if not HAVE_NUMBA:
            _, R = self._operators(bm)
            if elements is not None:
                R = R[:, _entry_columns(elements, nd)]
            out_grad += R @ g.reshape(-1)
            return
        scatter.scatter_vectors(g, _element_ids(bm, elements), bm.arrays, out_grad)

    def assemble_block(
        self,
        name: str,
        law,
        x: np.ndarray,
        kinematics,
        order: int,
        project: bool,
        out_grad: np.ndarray | None = None,
        out_hess: np.ndarray | None = None,
    ) -> float:
        """Elastic energy (J) of block `name` at positions x (n, 3); with order >= 1 adds its
        reduced gradient to out_grad, with order 2 its reduced Hessian (exact, or PSD-projected
        per integration point with `project`) to out_hess. One fused kernel: no element
        matrix is stored (softquad.fem.elastic.assemble_elastic)."""
        from softquad.fem.elastic import assemble_elastic

        bm = self.block(name)
        if kinematics.n_elements != bm.n_elements or 3 * kinematics.nodes_per_element != bm.dofs_per_element:
            raise SoftquadError(
                f"block {name!r}: the kinematics ({kinematics.n_elements} elements of "
                f"{kinematics.nodes_per_element} nodes) do not match the registered block "
                f"({bm.n_elements} elements of {bm.dofs_per_element} DOFs)"
            )
        if (order >= 1 and out_grad is None) or (order >= 2 and out_hess is None):
            raise SoftquadError(f"assemble_block(order={order}) needs out_grad (and out_hess for order 2)")
        return assemble_elastic(self, name, law, x, kinematics, order, project, out_grad, out_hess)

    # ------------------------------------------------------------------ former API
    def matrix_data(self, name: str, element_matrices: np.ndarray) -> np.ndarray:
        out = np.zeros(self.nnz)
        self.add_element_matrices(name, element_matrices, out)
        return out

    def vector(self, name: str, element_vectors: np.ndarray) -> np.ndarray:
        out = np.zeros(self.n)
        self.add_element_vectors(name, element_vectors, out)
        return out

    def csr(self, data: np.ndarray) -> sp.csr_matrix:
        A = sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
        A.has_sorted_indices = True
        return A

    # ------------------------------------------------------------------ NumPy fallback
    def _operators(self, bm: BlockMap) -> tuple[sp.csr_matrix, sp.csr_matrix]:
        """Sparse scatter operators vec(K_block) -> data and vec(g_block) -> g_red, built
        from the maps on first use (the NumPy path only)."""
        if bm._operators is None:
            bm._operators = scatter_operators(bm, self.nnz, self.n)
        return bm._operators


def _element_ids(bm: BlockMap, elements) -> np.ndarray:
    if elements is None:
        return np.arange(bm.n_elements, dtype=np.int64)
    el = np.ascontiguousarray(elements, dtype=np.int64)
    if el.size and (el.min() < 0 or el.max() >= bm.n_elements):
        raise SoftquadError(f"element indices must lie in [0, {bm.n_elements}), got {el.min()}..{el.max()}")
    return el


def _entry_columns(elements: np.ndarray, per_element: int) -> np.ndarray:
    el = np.asarray(elements, np.int64)
    return (el[:, None] * per_element + np.arange(per_element)).ravel()
