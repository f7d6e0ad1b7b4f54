r"""Adaptive refinement of the plate: an error indicator, the next mesh's sizes,
and the error of a level sequence against its extrapolated limit.

The indicator is Zienkiewicz & Zhu's recovery estimator (Int. J. Numer. Meth.
Engng 24, 337-357, 1987) in the plate's energy norm. The curvature
kappa_h = grad grad w_h of the C¹ (Argyris) deflection and the membrane strain
eps_h = sym grad u_h + (1/2) grad w_h (x) grad w_h are discontinuous across the
edges; their L2 projections kappa*, eps* onto continuous P3 (P1 with Morley)
are closer to the exact fields than kappa_h, eps_h themselves, so on a
triangle T

    eta_T^2 = int_T [ D |kappa_h - kappa*|^2 + Y_2D |eps_h - eps*|^2 ] dA     (k a^2)

(Frobenius norms: the energy norm with nu = 0 weights) measures the error
there, and sum_T eta_T^2 ~ 2 (E_h - E) for a smooth minimum. The next mesh
equidistributes it (Zienkiewicz & Zhu, Sec. 5): a triangle of size h_T gets
h_T (eta_bar / eta_T)^(1/p), eta_bar = eta_goal / sqrt(M) the permitted share of
each of the M triangles and eta_goal the current total over ``reduction``.
Where the d-cone bends -- the core, the fold, the rim layer of width ~ sqrt(hR)
-- the elements shrink; where it is a flat cone they grow.

Nothing here meshes or solves: :func:`fem.dcone.solve_ladder` drives the levels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


@dataclass(frozen=True)
class SizeRule:
    """How the indicator becomes the next mesh's element sizes.

    Attributes
    ----------
    order : float
        p in h_new = h_T (eta_bar / eta_T)^(1/p): the local convergence rate the
        rule assumes (lower refines harder).
    reduction : float
        The next level's target total indicator: this factor below the current.
    shrink, grow : float
        Per-level bounds of h_new / h_T.
    min_size, max_size : float
        Absolute bounds of the element size (a).
    grading : float
        Largest growth of the size per unit distance (gmsh meshes a size field
        that jumps with slivers).
    """

    order: float = 2.0
    reduction: float = 2.0
    shrink: float = 1 / 3
    grow: float = 2.0
    min_size: float = 0.05
    max_size: float = 6.0
    grading: float = 0.3


def _recovery(plate):
    """The continuous recovery space on the plate's quadrature: P3 for Argyris
    (its Hessian is cubic), P1 for Morley (constant)."""
    from skfem import Basis, ElementTriP1, ElementTriP3

    elem = ElementTriP3() if plate.conforming else ElementTriP1()
    return Basis(plate.skmesh, elem, quadrature=plate.basis.quadrature)


def _project(basis, fields: np.ndarray) -> np.ndarray:
    """L2 projections of the scalar fields (C, E, Q) onto ``basis``; (C, E, Q) back."""
    from skfem import BilinearForm

    from dcone.linalg import factorize

    @BilinearForm
    def mass(u, v, _):
        return u * v

    M = sp.csr_matrix(mass.assemble(basis))
    phi = np.array([basis.basis[i][0].value for i in range(basis.Nbfun)])  # (nb, E, Q)
    dx = basis.dx
    rhs = np.zeros((len(fields), basis.N))
    for c, f in enumerate(fields):
        np.add.at(rhs[c], basis.element_dofs, np.sum(phi * (f * dx)[None], axis=2))
    solve = factorize(M, require_pd=True).solve
    dofs = np.array([solve(b) for b in rhs])  # (C, N)
    return np.einsum("ieq,cie->ceq", phi, dofs[:, basis.element_dofs])


def error_indicator(plate, x: np.ndarray) -> dict:
    """The recovery indicator eta_T of every triangle (module docstring).

    Parameters
    ----------
    plate : fem.plate.FvKPlate
    x : (N,) array
        The plate's dofs.

    Returns
    -------
    dict
        ``eta`` (M,) k^(1/2) a: sqrt(eta_bend^2 + eta_stretch^2); ``bend``,
        ``stretch`` (M,): the squares of the two parts; ``total``: sqrt(sum eta^2).
    """
    bu, bw = plate.basis.split_bases()
    iu, iw = plate.basis.split_indices()
    w = bw.interpolate(x[iw])
    du = bu.interpolate(x[iu]).grad  # (2, 2, E, Q)
    g, H = w.grad, w.hess
    eps = 0.5 * (du + np.swapaxes(du, 0, 1)) + 0.5 * g[:, None] * g[None, :]
    comps = np.array([H[0, 0], H[0, 1], H[1, 1], eps[0, 0], eps[0, 1], eps[1, 1]])
    rec = _project(_recovery(plate), comps)
    d2 = (comps - rec) ** 2
    d2[[1, 4]] *= 2  # the off-diagonal entry counts twice in |.|_F^2
    dx = bw.dx
    md = plate.model
    bend = md.bending * np.sum(d2[:3].sum(axis=0) * dx, axis=1)
    stretch = md.young_2d * np.sum(d2[3:].sum(axis=0) * dx, axis=1)
    eta = np.sqrt(bend + stretch)
    return dict(eta=eta, bend=bend, stretch=stretch, total=float(np.sqrt(np.sum(eta**2))))


def triangle_sizes(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """The size h_T of every triangle: the side of the equilateral triangle of
    its area, h = sqrt(4 A / sqrt 3) (gmsh's element size); (M,) a."""
    p = points[triangles]
    a = 0.5 * np.abs((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                     - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))
    return np.sqrt(4 * a / np.sqrt(3))


def next_sizes(h: np.ndarray, eta: np.ndarray, rule: SizeRule) -> np.ndarray:
    """Zienkiewicz-Zhu equidistribution: h_T (eta_bar / eta_T)^(1/p), bounded.

    Parameters
    ----------
    h, eta : (M,) arrays
        Sizes and indicators of the triangles.
    rule : SizeRule

    Returns
    -------
    (M,) array
    """
    total = float(np.sqrt(np.sum(eta**2)))
    bar = total / rule.reduction / np.sqrt(len(eta))
    ratio = (bar / np.maximum(eta, 1e-300 * max(total, 1e-300))) ** (1.0 / rule.order)
    ratio = np.clip(ratio, rule.shrink, rule.grow)
    return np.clip(h * ratio, rule.min_size, rule.max_size)


def vertex_sizes(points: np.ndarray, triangles: np.ndarray, h: np.ndarray,
                 grading: float) -> np.ndarray:
    """Per-vertex sizes from per-triangle ones: the smallest incident one, then
    limited so that no size exceeds a neighbour's by more than ``grading`` times
    their distance (a few vectorised Bellman-Ford sweeps over the edges).

    Returns
    -------
    (N,) array
    """
    from dcone.topology import edges_from_triangles

    s = np.full(len(points), np.inf)
    np.minimum.at(s, triangles.ravel(), np.repeat(h, 3))
    e = edges_from_triangles(triangles)
    d = grading * np.linalg.norm(points[e[:, 0]] - points[e[:, 1]], axis=1)
    for _ in range(200):
        old = s.copy()
        np.minimum.at(s, e[:, 0], s[e[:, 1]] + d)
        np.minimum.at(s, e[:, 1], s[e[:, 0]] + d)
        if np.array_equal(s, old):
            break
    return s


def level_errors(values: list[float], scale: float) -> dict:
    """The error of the last of a sequence of levels against its extrapolated limit.

    With three levels whose last two changes d_{k-1}, d_k have one sign and
    shrink (ratio r = d_k / d_{k-1} in (0, 1)), the geometric (Richardson)
    limit Q_k + d_k r / (1 - r) is the estimate, its error never taken below
    the last change |d_k|. Otherwise the error is the
    last change |d_k| (two levels, or changes of alternating sign), or, where
    the changes grow without changing sign (r >= 1: not yet converging), the
    change over the last two levels, |d_k + d_{k-1}|.

    Parameters
    ----------
    values : list of float
        The quantity on each level, coarse to fine (at least two).
    scale : float
        What the error is relative to (|Q| for the energy, a region's int |K|
        for its signed int K).

    Returns
    -------
    dict
        ``value`` (the last), ``limit``, ``error`` (|limit - value| / scale),
        ``ratio`` (r, or None), ``method`` ("richardson" | "last change" |
        "growing changes").
    """
    q = np.asarray(values, dtype=float)
    d = np.diff(q)
    r = d[-1] / d[-2] if len(d) >= 2 and d[-2] != 0 else None
    if r is not None and 0 < r < 1:
        limit, method = q[-1] + d[-1] * r / (1 - r), "richardson"
    elif r is not None and r >= 1:
        limit, method = q[-1] + d[-1] + d[-2], "growing changes"
    else:
        limit, method, r = q[-1] + (d[-1] if len(d) else 0.0), "last change", None
    # never below the last change: a limit from three non-nested adaptive
    # meshes can be optimistic (r from two noisy changes)
    gap = max(abs(limit - q[-1]), abs(d[-1]) if len(d) else 0.0)
    err = gap / scale if scale > 0 else float(gap > 0)
    return dict(value=float(q[-1]), limit=float(limit), error=float(err),
                ratio=None if r is None else float(r), method=method)


def sequence_errors(levels: list[dict]) -> dict:
    """:func:`level_errors` of every quantity of a list of level records.

    Parameters
    ----------
    levels : list of dict
        Each ``{"quantities": {name: [value, scale]}}``, coarse to fine.

    Returns
    -------
    dict
        name -> :func:`level_errors`; empty with fewer than two levels.
    """
    if len(levels) < 2:
        return {}
    names = levels[-1]["quantities"]
    return {n: level_errors([lv["quantities"][n][0] for lv in levels],
                            levels[-1]["quantities"][n][1]) for n in names}
