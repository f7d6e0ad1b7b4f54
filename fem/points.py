"""Evaluating scikit-fem fields at arbitrary points, fast."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

POINT_BLOCK = 100_000  # points evaluated at once by field_at
# How far outside its nearest triangle a point carried between two meshes of
# one sheet may lie, in barycentric units: two polygons of a curved outline (a
# disk's edge) differ by the sagitta l^2 / 8 R_p, a fraction l / 8 R_p of an
# element, and the field there is the triangle's polynomial continued
TRANSFER_REACH = 0.1


def triangle_finder(skmesh):
    """Point location on a triangle mesh: matplotlib's trapezoid map, O(log M) a point.

    (scikit-fem's own finder tests every point against the union of all
    candidate triangles: quadratic in the number of points.)
    """
    from matplotlib.tri import Triangulation

    tri = Triangulation(skmesh.p[0], skmesh.p[1], skmesh.t.T)
    return tri.get_trifinder()


def point_values(basis, points: np.ndarray, finder=None, reach: float = 1e-6) -> sp.coo_matrix:
    """Sparse evaluation matrix of ``basis`` at ``points`` (2, n), as ``basis.probes``.

    Rows are the components' values (component-major), columns the dofs. A
    point outside the mesh is evaluated on its nearest triangle if it lies at
    most ``reach`` outside it in barycentric coordinates (default: on it to
    round-off); else ValueError names it.
    """
    x = np.asarray(points, dtype=float)
    finder = triangle_finder(basis.mesh) if finder is None else finder
    cells = np.asarray(finder(x[0], x[1]), dtype=np.int64)
    lost = np.flatnonzero(cells < 0)
    if len(lost):
        # points on the outline that round-off (or another polygon of a curved
        # outline) put outside: the nearest triangle, within ``reach``
        from scipy.spatial import cKDTree

        m = basis.mesh
        cen = m.p[:, m.t].mean(axis=1).T
        cand = cKDTree(cen).query(x[:, lost].T, k=min(6, m.t.shape[1]))[1].reshape(len(lost), -1)
        for i, row in zip(lost, cand, strict=True):
            X = basis.mapping.invF(x[:, [i]][:, :, None], tind=row)[:, :, 0]
            bad = np.maximum.reduce([-X[0], -X[1], X[0] + X[1] - 1])
            j = int(np.argmin(bad))
            if bad[j] > reach:
                raise ValueError(f"point ({x[0, i]:.6g}, {x[1, i]:.6g}) is outside the mesh")
            cells[i] = row[j]
    local = basis.mapping.invF(x[:, :, np.newaxis], tind=cells)
    phis = np.array([basis.elem.gbasis(basis.mapping, local, k, tind=cells)[0]
                     for k in range(basis.Nbfun)]).ravel()
    comp = int(np.prod(basis._base_tensor_order))
    rows = np.tile(np.arange(comp * x.shape[1]), basis.Nbfun)
    cols = basis.element_dofs[:, np.tile(cells, comp)].ravel()
    return sp.coo_matrix((phis, (rows, cols)), shape=(comp * x.shape[1], basis.N))


def field_at(basis, dofs: np.ndarray, mirror: bool = False, finder=None,
             reach: float = 1e-6):
    """A callable evaluating a scalar or 2-vector field of ``basis`` at points
    (``reach``: of :func:`point_values`).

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
        v = np.concatenate([(point_values(basis, b, finder, reach) @ dofs).reshape(-1, b.shape[1])
                            for b in blocks], axis=1)
        if len(v) == 2:
            v[1, flip] *= -1
        return v

    return f


def component_basis(basis, k: int, intorder: int | None = None):
    """Component ``k`` of a plate's composite basis alone (as
    ``basis.split_bases()[k]``: 0 the vector u, 1 the w), on the basis's own
    quadrature or a rule of order ``intorder``. One component's tables at a
    time, where ``split_bases`` tabulates all of them at once."""
    from skfem import CellBasis

    elem = basis.elem.elems[k]
    if intorder is not None:
        return CellBasis(basis.mesh, elem, basis.mapping, intorder=intorder)
    return CellBasis(basis.mesh, elem, basis.mapping, quadrature=basis.quadrature)


@dataclass
class PlateField:
    """A solved plate's u and w as fields to evaluate anywhere on its sheet, without
    the plate: its bases on one quadrature point an element (point evaluation
    needs the mesh, the elements and the dofs, not the tables), so that the
    plate itself can be let go of before the next one is built. A point up to
    :data:`TRANSFER_REACH` outside the plate's mesh (where another mesh of a
    curved edge bulges past this one's polygon) takes its nearest triangle's
    polynomial.

    ``u``, ``w``: callables, points (2, n) -> (2, n) and (1, n) (:func:`field_at`).
    """

    u: object
    w: object

    @classmethod
    def of(cls, plate, x: np.ndarray) -> PlateField:
        finder = triangle_finder(plate.skmesh)
        mirror = plate.mesh.is_half
        iu, iw = plate.basis.split_indices()
        return cls(u=field_at(component_basis(plate.basis, 0, 1), x[iu], mirror, finder,
                              TRANSFER_REACH),
                   w=field_at(component_basis(plate.basis, 1, 1), x[iw], mirror, finder,
                              TRANSFER_REACH))


def transfer(plate_from, x_from: np.ndarray, plate_to) -> np.ndarray:
    """A plate state carried onto another mesh of the same sheet (L2 projections).

    u (vector Lagrange) and w (Morley or Argyris) of ``plate_from`` are evaluated at the
    quadrature points of ``plate_to`` and projected onto its spaces; the
    prescribed centre deflection of ``plate_to`` is set exactly. Used for mesh
    continuation: a coarse solve, then Newton from its transfer.

    Parameters
    ----------
    plate_from : fem.plate.FvKPlate, or PlateField
        The solved plate, or its fields (:meth:`PlateField.of`, which lets the
        plate go before ``plate_to`` is built).
    x_from : (N_from,) array or None
        Its state (None with a :class:`PlateField`).
    plate_to : fem.plate.FvKPlate

    Returns
    -------
    (N_to,) array
    """
    from fem.assembly import l2_project

    source = plate_from if isinstance(plate_from, PlateField) else PlateField.of(plate_from,
                                                                                 x_from)

    def at_quadrature(f, vector):
        def sample(p):  # p (2, E, Q) -> (2, E, Q) or (E, Q)
            v = f(np.reshape(p, (2, -1)))
            return v.reshape(((2,) if vector else ()) + np.shape(p)[1:])

        return sample

    iu1, iw1 = plate_to.basis.split_indices()
    x = np.zeros(plate_to.N)
    # one component's tables at a time: at the ladder's last level they are GBs
    x[iu1] = l2_project(component_basis(plate_to.basis, 0), at_quadrature(source.u, True))
    x[iw1] = l2_project(component_basis(plate_to.basis, 1), at_quadrature(source.w, False))
    if plate_to.model.deflection is not None:
        x[plate_to.centre_w] = plate_to.model.deflection
    return x
