"""Evaluating scikit-fem fields at arbitrary points, fast."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

POINT_BLOCK = 100_000  # points evaluated at once by field_at


def triangle_finder(skmesh):
    """Point location on a triangle mesh: matplotlib's trapezoid map, O(log M) a point.

    (scikit-fem's own finder tests every point against the union of all
    candidate triangles: quadratic in the number of points.)
    """
    from matplotlib.tri import Triangulation

    tri = Triangulation(skmesh.p[0], skmesh.p[1], skmesh.t.T)
    return tri.get_trifinder()


def point_values(basis, points: np.ndarray, finder=None) -> sp.coo_matrix:
    """Sparse evaluation matrix of ``basis`` at ``points`` (2, n), as ``basis.probes``.

    Rows are the components' values (component-major), columns the dofs.
    Raises ValueError naming a point outside the mesh.
    """
    x = np.asarray(points, dtype=float)
    finder = triangle_finder(basis.mesh) if finder is None else finder
    cells = np.asarray(finder(x[0], x[1]), dtype=np.int64)
    lost = np.flatnonzero(cells < 0)
    if len(lost):
        # points on the outline that round-off put outside: the nearest
        # triangle, accepted only if the point is on it to round-off
        from scipy.spatial import cKDTree

        m = basis.mesh
        cen = m.p[:, m.t].mean(axis=1).T
        cand = cKDTree(cen).query(x[:, lost].T, k=min(6, m.t.shape[1]))[1].reshape(len(lost), -1)
        for i, row in zip(lost, cand, strict=True):
            X = basis.mapping.invF(x[:, [i]][:, :, None], tind=row)[:, :, 0]
            bad = np.maximum.reduce([-X[0], -X[1], X[0] + X[1] - 1])
            j = int(np.argmin(bad))
            if bad[j] > 1e-6:
                raise ValueError(f"point ({x[0, i]:.6g}, {x[1, i]:.6g}) is outside the mesh")
            cells[i] = row[j]
    local = basis.mapping.invF(x[:, :, np.newaxis], tind=cells)
    phis = np.array([basis.elem.gbasis(basis.mapping, local, k, tind=cells)[0]
                     for k in range(basis.Nbfun)]).ravel()
    comp = int(np.prod(basis._base_tensor_order))
    rows = np.tile(np.arange(comp * x.shape[1]), basis.Nbfun)
    cols = basis.element_dofs[:, np.tile(cells, comp)].ravel()
    return sp.coo_matrix((phis, (rows, cols)), shape=(comp * x.shape[1], basis.N))


def field_at(basis, dofs: np.ndarray, mirror: bool = False, finder=None):
    """A callable evaluating a scalar or 2-vector field of ``basis`` at points.

    On a mirror half-sheet (``mirror``) a point with y < 0 is read at its image,
    and a vector field's second component changes sign there: the d-cone's w,
    u_x and the slope's x-part are even in y, u_y and the slope's y-part odd.

    Returns
    -------
    callable
        ``f(points)``, points (2, n) -> values (components, n).
    """
    finder = triangle_finder(basis.mesh) if finder is None else finder

    def f(points):
        q = np.array(points, dtype=float)
        flip = q[1] < 0 if mirror else np.zeros(q.shape[1], dtype=bool)
        q[1, flip] *= -1
        # in blocks: the evaluation matrix and the basis tables behind it take
        # ~0.5 kB a point (an Argyris w), the ladder's peak memory in one piece
        blocks = [q[:, i:i + POINT_BLOCK] for i in range(0, max(q.shape[1], 1), POINT_BLOCK)]
        v = np.concatenate([(point_values(basis, b, finder) @ dofs).reshape(-1, b.shape[1])
                            for b in blocks], axis=1)
        if len(v) == 2:
            v[1, flip] *= -1
        return v

    return f


def transfer(plate_from, x_from: np.ndarray, plate_to) -> np.ndarray:
    """A plate state carried onto another mesh of the same sheet (L2 projections).

    u (vector Lagrange) and w (Morley or Argyris) of ``plate_from`` are evaluated at the
    quadrature points of ``plate_to`` and projected onto its spaces; the
    prescribed centre deflection of ``plate_to`` is set exactly. Used for mesh
    continuation: a coarse solve, then Newton from its transfer.

    Parameters
    ----------
    plate_from, plate_to : fem.plate.FvKPlate
    x_from : (N_from,) array

    Returns
    -------
    (N_to,) array
    """
    from fem.assembly import l2_project

    bu0, bw0 = plate_from.basis.split_bases()
    iu0, iw0 = plate_from.basis.split_indices()
    finder = triangle_finder(plate_from.skmesh)
    mirror = plate_from.mesh.is_half

    def sample(basis, dofs, vector):
        f = field_at(basis, dofs, mirror, finder)

        def at_quadrature(p):  # p (2, E, Q) -> (2, E, Q) or (E, Q)
            v = f(np.reshape(p, (2, -1)))
            return v.reshape(((2,) if vector else ()) + np.shape(p)[1:])

        return at_quadrature

    bu1, bw1 = plate_to.basis.split_bases()
    iu1, iw1 = plate_to.basis.split_indices()
    x = np.zeros(plate_to.N)
    x[iu1] = l2_project(bu1, sample(bu0, x_from[iu0], True))
    x[iw1] = l2_project(bw1, sample(bw0, x_from[iw0], False))
    if plate_to.model.deflection is not None:
        x[plate_to.centre_w] = plate_to.model.deflection
    return x
