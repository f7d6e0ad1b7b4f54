"""Topology of oriented triangle meshes: edges, hinges and boundary.

Pure functions over integer arrays; they know nothing about which model made
the mesh.
"""

from __future__ import annotations

import numpy as np


def edges_from_triangles(triangles: np.ndarray) -> np.ndarray:
    """Unique undirected edges of a triangle mesh.

    Parameters
    ----------
    triangles : (M, 3) int array
        Vertex indices of each triangle.

    Returns
    -------
    edges : (E, 2) int array
        Each edge once, as ``(i, j)`` with ``i < j``, sorted lexicographically.
    """
    t = np.asarray(triangles)
    e = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    e.sort(axis=1)
    return np.unique(e, axis=0)


def hinges_from_triangles(triangles: np.ndarray, return_triangles: bool = False):
    """Pairs of triangles that share an edge (the bending hinges).

    The triangles must be consistently oriented, so that a shared edge appears
    as ``(i, j)`` in one triangle and ``(j, i)`` in the other.

    Parameters
    ----------
    triangles : (M, 3) int array
    return_triangles : bool
        Also return the rows of ``triangles`` the two triangles of each hinge are.

    Returns
    -------
    hinges : (H, 4) int array
        ``(i, j, k, l)``: the shared edge ``(i, j)``, the third vertex ``k`` of the
        triangle ``(i, j, k)`` and the third vertex ``l`` of ``(j, i, l)``; both
        triangles keep the mesh orientation (each is a cyclic rotation of its
        row of ``triangles``, so it has the same oriented normal).
    hinge_triangles : (H, 2) int array
        With ``return_triangles``: the rows of ``(i, j, k)`` and ``(j, i, l)``.

    Raises
    ------
    ValueError
        If the orientation is inconsistent or an edge has more than two triangles.
    """
    t = np.asarray(triangles, dtype=np.int64)
    m = len(t)
    # directed edges (a, b) with the opposite vertex c, in triangle order
    a = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    b = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
    c = np.concatenate([t[:, 2], t[:, 0], t[:, 1]])
    n = int(t.max()) + 1 if m else 0
    key = a * n + b
    rev = b * n + a
    if len(np.unique(key)) != len(key):
        raise ValueError("triangles are not consistently oriented (a directed edge repeats)")
    order = np.argsort(key)
    pos = np.searchsorted(key[order], rev)
    pos = np.minimum(pos, len(key) - 1)
    partner = order[pos]
    has = key[partner] == rev
    # keep each interior edge once: the directed copy with a < b
    sel = has & (a < b)
    hinges = np.stack([a[sel], b[sel], c[sel], c[partner[sel]]], axis=1)
    if not return_triangles:
        return hinges
    # directed edge e belongs to triangle e mod m (the three blocks above)
    return hinges, np.stack([np.flatnonzero(sel) % m, partner[sel] % m], axis=1)


def boundary_edges(triangles: np.ndarray) -> np.ndarray:
    """Directed boundary edges ``(a, b)`` (with the mesh orientation), shape (B, 2)."""
    t = np.asarray(triangles, dtype=np.int64)
    a = np.concatenate([t[:, 0], t[:, 1], t[:, 2]])
    b = np.concatenate([t[:, 1], t[:, 2], t[:, 0]])
    n = int(t.max()) + 1
    key = a * n + b
    rev = b * n + a
    inner = np.isin(rev, key)
    return np.stack([a[~inner], b[~inner]], axis=1)


def boundary_vertices(triangles: np.ndarray, n_vertices: int | None = None) -> np.ndarray:
    """Boolean mask (N,) of the vertices on the mesh boundary."""
    t = np.asarray(triangles)
    n = int(t.max()) + 1 if n_vertices is None else n_vertices
    mask = np.zeros(n, dtype=bool)
    mask[boundary_edges(t).ravel()] = True
    return mask
