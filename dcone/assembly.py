"""Scatter dense element blocks into one sparse matrix with a reused pattern."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
from numba import njit


@njit(cache=True, error_model="numpy")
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
        d = int(dofs_per_vertex)
        nd = n_vertices * d
        free = np.ones(nd, dtype=bool) if free is None else np.asarray(free, dtype=bool)
        self.n = int(free.sum())
        self.free = free
        index = -np.ones(nd, dtype=np.int64)
        index[free] = np.arange(self.n)
        # the vertex-pair pattern: one sort over the B_t n_t^2 vertex pairs
        # (d^2 = 9 times fewer keys than the dof pairs)
        conns = [np.asarray(c, dtype=np.int64).reshape(len(c), -1) for c in connectivity]
        keys = np.concatenate([(c[:, :, None] * n_vertices + c[:, None, :]).ravel()
                               for c in conns])
        vuniq, vslot = np.unique(keys, return_inverse=True)
        vcol = vuniq % n_vertices
        vptr = np.searchsorted(vuniq // n_vertices, np.arange(n_vertices + 1))
        deg = np.diff(vptr)
        # the pattern over all dofs, in CSR order: vertex row p, dof i, then its
        # neighbours q ascending, dof j; dof row (p, i) starts at
        # d^2 vptr[p] + i d deg[p], and (q, j) sits d (slot(p, q) - vptr[p]) + j into it
        row_start = d * d * vptr[:-1, None] + np.arange(d)[None, :] * (d * deg)[:, None]
        pos = np.arange(d * d * len(vuniq))
        vp = np.repeat(np.arange(n_vertices), d * d * deg)
        local = pos - d * d * vptr[vp]
        rest = local % (d * deg[vp])
        rows = d * vp + local // (d * deg[vp])
        cols = d * vcol[vptr[vp] + rest // d] + rest % d
        # keep the free rows and columns, renumbered
        keep = free[rows] & free[cols]
        renumber = np.where(keep, np.cumsum(keep) - 1, -1)
        self.indices = index[cols[keep]].astype(np.int32)
        self.indptr = np.searchsorted(index[rows[keep]], np.arange(self.n + 1)).astype(np.int32)
        self.nnz = int(keep.sum())
        # per term, the slot of every block entry (e, a, i, b, j); -1 on a fixed dof
        self._slots = []
        start = 0
        ar = np.arange(d)
        for c in conns:
            nb, nt = c.shape
            vs = vslot[start:start + nb * nt * nt].reshape(nb, nt, nt)
            start += nb * nt * nt
            full = (row_start[c][:, :, :, None, None]
                    + (d * (vs - vptr[c][:, :, None]))[:, :, None, :, None]
                    + ar)
            self._slots.append(renumber[full.reshape(-1)])

    def assemble(self, blocks: Sequence[np.ndarray]) -> sp.csr_matrix:
        """Sum the blocks (same order as the connectivity) into a CSR matrix."""
        data = np.zeros(self.nnz)
        for b, slot in zip(blocks, self._slots, strict=True):
            values = np.ascontiguousarray(b, dtype=np.float64).reshape(-1)
            if values.size != slot.size:
                raise ValueError(f"blocks of {values.size} entries for a pattern of {slot.size}")
            _scatter_add(data, slot, values)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
