"""Scatter dense element blocks into one sparse matrix with a reused pattern."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
from numba import njit


@njit(cache=True)
def _scatter_add(data, slot, values):  # pragma: no cover - compiled
    """``data[slot[e]] += values[e]`` for every ``e`` with ``slot[e] >= 0``."""
    for e in range(slot.shape[0]):
        k = slot[e]
        if k >= 0:
            data[k] += values[e]


class BlockAssembler:
    """Sparse assembly of element Hessian blocks onto a fixed sparsity pattern.

    The pattern (CSR indices and the map from every block entry to its slot,
    -1 for an entry on a fixed dof) is computed once from the element
    connectivity; each :meth:`assemble` is then one compiled pass over the
    blocks, with no temporary copies.

    Parameters
    ----------
    connectivity : sequence of (B_t, n_t) int arrays
        For each term, the vertices of its elements, in the order the blocks
        will be passed to :meth:`assemble`.
    n_vertices : int
    dofs_per_vertex : int
        Degrees of freedom per vertex (3 for xyz), interleaved.
    free : (n_vertices * dofs_per_vertex,) bool array, optional
        Degrees of freedom kept; the matrix is assembled on these only.
    """

    def __init__(
        self,
        connectivity: Sequence[np.ndarray],
        n_vertices: int,
        dofs_per_vertex: int = 3,
        free: np.ndarray | None = None,
    ):
        nd = n_vertices * dofs_per_vertex
        free = np.ones(nd, dtype=bool) if free is None else np.asarray(free, dtype=bool)
        index = -np.ones(nd, dtype=np.int64)
        index[free] = np.arange(int(free.sum()))
        self.n = int(free.sum())
        self.free = free
        keys, keeps = [], []
        ar = np.arange(dofs_per_vertex)
        for conn in connectivity:
            conn = np.asarray(conn, dtype=np.int64)
            dofs = (dofs_per_vertex * conn[:, :, None] + ar).reshape(len(conn), -1)
            fd = index[dofs]
            r = np.broadcast_to(fd[:, :, None], fd.shape + fd.shape[1:]).ravel()
            c = np.broadcast_to(fd[:, None, :], fd.shape + fd.shape[1:]).ravel()
            keep = (r >= 0) & (c >= 0)
            keeps.append(keep)
            keys.append(r[keep] * self.n + c[keep])
        key = np.concatenate(keys)
        uniq, slot = np.unique(key, return_inverse=True)
        # per term, the slot of every block entry (-1: a fixed dof)
        self._slots = []
        start = 0
        for keep in keeps:
            full = -np.ones(keep.size, dtype=np.int64)
            count = int(keep.sum())
            full[keep] = slot[start:start + count]
            start += count
            self._slots.append(full)
        self._rows = uniq // self.n
        self.indices = (uniq % self.n).astype(np.int32)
        self.indptr = np.searchsorted(self._rows, np.arange(self.n + 1)).astype(np.int32)
        self.nnz = len(uniq)
        diag = self._rows == self.indices
        self.diagonal_slots = np.flatnonzero(diag)

    def assemble(self, blocks: Sequence[np.ndarray]) -> sp.csr_matrix:
        """Sum the blocks (same order as the connectivity) into a CSR matrix."""
        data = np.zeros(self.nnz)
        for b, slot in zip(blocks, self._slots, strict=True):
            values = np.ascontiguousarray(b, dtype=np.float64).reshape(-1)
            if values.size != slot.size:
                raise ValueError(f"blocks of {values.size} entries for a pattern of {slot.size}")
            _scatter_add(data, slot, values)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
