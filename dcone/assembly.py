"""Scatter dense element blocks into one sparse matrix with a reused pattern."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp


def scatter_rows(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """``out[index[k]] += values[k]`` for rows of ``values`` (K, d) -> (n, d).

    One ``np.bincount`` per column: several times faster than ``np.add.at``.
    """
    index = np.asarray(index).ravel()
    values = np.asarray(values).reshape(len(index), -1)
    return np.stack([np.bincount(index, values[:, c], minlength=n)
                     for c in range(values.shape[1])], axis=1)


class BlockAssembler:
    """Sparse assembly of element Hessian blocks onto a fixed sparsity pattern.

    The pattern (CSR indices and the map from every block entry to its slot) is
    computed once from the element connectivity; each :meth:`assemble` is then a
    single ``np.bincount``.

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
        self._keeps = keeps
        key = np.concatenate(keys)
        uniq, self._slot = np.unique(key, return_inverse=True)
        self._rows = uniq // self.n
        self.indices = (uniq % self.n).astype(np.int32)
        self.indptr = np.searchsorted(self._rows, np.arange(self.n + 1)).astype(np.int32)
        self.nnz = len(uniq)
        diag = self._rows == self.indices
        self.diagonal_slots = np.flatnonzero(diag)

    def assemble(self, blocks: Sequence[np.ndarray]) -> sp.csr_matrix:
        """Sum the blocks (same order as the connectivity) into a CSR matrix."""
        vals = np.concatenate([b.reshape(-1)[k] for b, k in zip(blocks, self._keeps, strict=True)])
        data = np.bincount(self._slot, weights=vals, minlength=self.nnz)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
