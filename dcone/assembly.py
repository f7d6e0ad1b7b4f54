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


@njit(cache=True)
def _counting_order(keys, n_keys, within):  # pragma: no cover - compiled
    """Stable counting sort: the order of ``within`` (indices) by ``keys[within]``."""
    count = np.zeros(n_keys + 1, dtype=np.int64)
    for k in within:
        count[keys[k] + 1] += 1
    fill = np.cumsum(count)
    out = np.empty(within.shape[0], dtype=np.int64)
    for k in within:
        out[fill[keys[k]]] = k
        fill[keys[k]] += 1
    return out


@njit(cache=True)
def _pair_pattern(rows, cols, n_vertices):  # pragma: no cover - compiled
    """Unique (row, col) vertex pairs in CSR order, and each input pair's slot.

    Two stable counting sorts (by column, then by row: a radix sort), then one
    pass that merges duplicates: O(K + n) for K pairs, against a global sort of
    K int64 keys (10M pairs of an 80k-dof Argyris plate: 0.85 s against
    ``np.unique``'s 1.46 s; the whole pattern build 2.8 -> 1.4 s).

    Returns ``vptr`` (n_vertices + 1,), ``vcol`` (unique pairs,), ``vslot`` (K,).
    """
    K = rows.shape[0]
    order = _counting_order(rows, n_vertices,
                            _counting_order(cols, n_vertices, np.arange(K)))
    vslot = np.empty(K, dtype=np.int64)
    vcol = np.empty(K, dtype=np.int64)
    vptr = np.zeros(n_vertices + 1, dtype=np.int64)
    n = 0
    last_r, last_c = -1, -1
    for k in order:
        r, c = rows[k], cols[k]
        if r != last_r or c != last_c:
            vcol[n] = c
            n += 1
            vptr[r + 1] = n
            last_r, last_c = r, c
        vslot[k] = n - 1
    for r in range(n_vertices):  # rows without pairs end where the previous did
        if vptr[r + 1] < vptr[r]:
            vptr[r + 1] = vptr[r]
    return vptr, vcol[:n].copy(), vslot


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
        # the vertex-pair pattern from the B_t n_t^2 vertex pairs (d^2 = 9 times
        # fewer than the dof pairs), by a compiled counting sort
        conns = [np.asarray(c, dtype=np.int64).reshape(len(c), -1) for c in connectivity]
        prow = np.concatenate([np.broadcast_to(c[:, :, None], (*c.shape, c.shape[1])).ravel()
                               for c in conns])
        pcol = np.concatenate([np.broadcast_to(c[:, None, :], (*c.shape, c.shape[1])).ravel()
                               for c in conns])
        vptr, vcol, vslot = _pair_pattern(prow, pcol, n_vertices)
        nv = len(vcol)
        deg = np.diff(vptr)
        # the pattern over all dofs, in CSR order: vertex row p, dof i, then its
        # neighbours q ascending, dof j; dof row (p, i) starts at
        # d^2 vptr[p] + i d deg[p], and (q, j) sits d (slot(p, q) - vptr[p]) + j into it
        if d == 1:  # one dof per vertex: the vertex pattern is the pattern
            rows = np.repeat(np.arange(n_vertices), deg)
            cols = vcol
        else:
            row_start = d * d * vptr[:-1, None] + np.arange(d)[None, :] * (d * deg)[:, None]
            pos = np.arange(d * d * nv)
            vp = np.repeat(np.arange(n_vertices), d * d * deg)
            local = pos - d * d * vptr[vp]
            rest = local % (d * deg[vp])
            rows = d * vp + local // (d * deg[vp])
            cols = d * vcol[vptr[vp] + rest // d] + rest % d
        # keep the free rows and columns, renumbered
        keep = free[rows] & free[cols]
        # int32 slots (the nnz is far below 2^31): half the memory of the
        # largest arrays here (the hinges' 144 slots each) and of every
        # assembly's reads
        renumber = np.where(keep, np.cumsum(keep) - 1, -1).astype(np.int32)
        self.indices = index[cols[keep]].astype(np.int32)
        self.indptr = np.searchsorted(index[rows[keep]], np.arange(self.n + 1)).astype(np.int32)
        self.nnz = int(keep.sum())
        # per term, the slot of every block entry (e, a, i, b, j); -1 on a fixed dof
        self._slots = []
        self._block_counts = [len(c) for c in conns]
        self._buffers = {}
        start = 0
        ar = np.arange(d)
        for c in conns:
            nb, nt = c.shape
            vs = vslot[start:start + nb * nt * nt]
            start += nb * nt * nt
            if d == 1:
                self._slots.append(renumber[vs])
                continue
            vs = vs.reshape(nb, nt, nt)
            full = (row_start[c].astype(np.int32)[:, :, :, None, None]
                    + (d * (vs - vptr[c][:, :, None])).astype(np.int32)[:, :, None, :, None]
                    + ar.astype(np.int32))
            self._slots.append(renumber[full.reshape(-1)])

    def block_buffer(self, term: int) -> np.ndarray:
        """A reusable (B_t, d n_t, d n_t) array for the blocks of term ``term``.

        The same array on every call: a caller assembling one Hessian after
        another writes the blocks into it instead of a fresh array (which, past
        glibc's largest mmap threshold of 32 MB, is page-faulted in anew each
        time). Valid until the next call's blocks overwrite it.
        """
        buf = self._buffers.get(term)
        if buf is None:
            size = self._slots[term].size // self._block_counts[term]
            side = int(round(size ** 0.5))
            buf = self._buffers[term] = np.empty((self._block_counts[term], side, side))
        return buf

    def assemble(self, blocks: Sequence[np.ndarray]) -> sp.csr_matrix:
        """Sum the blocks (same order as the connectivity) into a CSR matrix."""
        data = np.zeros(self.nnz)
        for b, slot in zip(blocks, self._slots, strict=True):
            values = np.ascontiguousarray(b, dtype=np.float64).reshape(-1)
            if values.size != slot.size:
                raise ValueError(f"blocks of {values.size} entries for a pattern of {slot.size}")
            _scatter_add(data, slot, values)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))
