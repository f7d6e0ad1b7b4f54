r"""The plate's rim as the lattice's potential: quadrature, strength, measures.

The lattice's rim (paper Sec. II.A) is the repulsion
:math:`U = \sum_i C_p / [(\rho_i - R)^2 + z_i^2]^4` of the circle
:math:`\rho = R, z = 0` on the lattice points. On the plate it is the same
repulsion as an area density (:class:`fem.assembly.RimPotential`),

.. math::
    U = \int_\Omega \frac{C_p / A_v}{[(\rho(X) - R)^2 + w(X)^2]^4}\,dA,
    \qquad \rho = |X + u(X)|,\quad A_v = \tfrac{\sqrt3}{2} a^2,

so that :math:`\sum_i C_p / d_i^8 \approx \int u_{rim}\,dA`. This module chooses
its quadrature (:func:`potential_bases`), estimates and calibrates C_p by the
lattice's rule (:func:`estimate_rim_strength`, :func:`calibrate_rim_strength`)
and measures the contact (:func:`rim_distance_min`,
:func:`potential_contact_height`, :func:`rim_reaction_per_azimuth`).

Quadrature. The density varies on the scale of the stand-off d (~ 1 a) from
the rim circle, comparable to the rim's element size (``fem.rim_size``, default
``mesh_size / 3``: 1 a at mesh 3). As a function along the sheet,
:math:`1/(t^2 + d^2)^4` is analytic with poles at distance d off the real axis,
so a degree-p rule on an element of size h at distance delta from the rim
converges like :math:`\beta^{p+1}`, :math:`\beta = \tau / (1 + \sqrt{1 + \tau^2})`,
:math:`\tau = h / (2 D)`, :math:`D = \sqrt{\delta^2 + \ell^2}` (the pole's
distance from the element; ell the resolved stand-off, ``rim_spacing``). Each
element gets the cheapest rule -- a scikit-fem triangle rule of order <= 19, or
the order-19 rule on each of n^2 congruent sub-triangles -- whose estimate
:math:`C \beta^{p+1}` is below :data:`QUADRATURE_TOL` (:func:`element_rules`);
far from the rim that is a few points, at the rim order 19 (subdivided on
coarse meshes). Measured over a flat sheet at height d against an
over-resolved rule (order 19 on 36 sub-triangles everywhere), on meshes 2-6
with rim elements of mesh / 3: relative error 2e-9 - 2e-8 at d = 0.5 a and
2 a, <= 7e-10 at d = 1 a; against the closed form, tests/test_fem_rim_potential.py.
The paper sheet at mesh 3 (7448 triangles, 101k dofs, Argyris): 169k points
(55 MB of tabulated values), set-up +2 s, energy and gradient 0.05 against
the penalty plate's 0.02 s, the tangent 0.21 against 0.09 s.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

# the rule-selection target: the estimated relative error of each element's
# integral (the constant C of the estimate is QUADRATURE_SAFETY)
QUADRATURE_TOL = 1e-9
QUADRATURE_SAFETY = 100.0
MAX_SUBDIVISIONS = 8
AREA_PER_VERTEX = np.sqrt(3.0) / 2  # the triangular lattice's area per vertex / a^2


def triangle_rule(order: int, n: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A rule on the reference triangle (0, 0), (1, 0), (0, 1): scikit-fem's of
    ``order`` on each of the n^2 congruent sub-triangles of its n-fold subdivision.

    Returns
    -------
    X : (2, Q) array
        Points, Q = n^2 times the order's points.
    W : (Q,) array
        Weights, summing to 1/2 (the triangle's area).
    """
    from skfem.quadrature import get_quadrature
    from skfem.refdom import RefTri

    X0, W0 = get_quadrature(RefTri, order)
    if n == 1:
        return X0, W0
    pts, wts = [], []
    for i in range(n):
        for j in range(n - i):
            # the upward sub-triangle at (i, j), and the downward one above it
            tris = [((i, j), (i + 1, j), (i, j + 1))]
            if i + j < n - 1:
                tris.append(((i + 1, j + 1), (i, j + 1), (i + 1, j)))
            for v0, v1, v2 in tris:
                v0, v1, v2 = (np.array(v, dtype=float) / n for v in (v0, v1, v2))
                pts.append(v0[:, None] + np.outer(v1 - v0, X0[0]) + np.outer(v2 - v0, X0[1]))
                wts.append(W0 / n**2)
    return np.concatenate(pts, axis=1), np.concatenate(wts)


def _rule_ladder() -> list[tuple[int, int, int]]:
    """(points, order, subdivisions) of the candidate rules, cheapest first: one
    per distinct scikit-fem rule (orders 2-19), then order 19 subdivided."""
    from skfem.quadrature import get_quadrature
    from skfem.refdom import RefTri

    ladder, seen = [], set()
    for order in range(19, 1, -1):  # the highest order of each distinct rule
        npts = get_quadrature(RefTri, order)[0].shape[1]
        if npts not in seen:
            seen.add(npts)
            ladder.append((npts, order, 1))
    top = get_quadrature(RefTri, 19)[0].shape[1]
    ladder += [(top * n * n, 19, n) for n in range(2, MAX_SUBDIVISIONS + 1)]
    return sorted(ladder)


def element_rules(points: np.ndarray, triangles: np.ndarray, radius: float, length: float,
                  tol: float = QUADRATURE_TOL) -> np.ndarray:
    r"""The quadrature rule of each element for the rim potential.

    For element e of size h (longest edge) whose vertices lie at least delta
    from the rim circle (less the chord sag :math:`h^2 / 8R`), the cheapest
    rule (order p, n-fold subdivision) with
    :math:`C \beta^{p+1} \le` ``tol``, :math:`\beta = \tau/(1 + \sqrt{1 + \tau^2})`,
    :math:`\tau = h / (2 n \sqrt{\delta^2 + \ell^2})`, C = QUADRATURE_SAFETY; the
    finest candidate where none reaches it.

    Parameters
    ----------
    points : (N, 2) array
        Reference vertices (length).
    triangles : (M, 3) int array
    radius : float
        Rim radius R (length).
    length : float
        The stand-off ell the rules resolve (length; the lattice spacing a).
    tol : float

    Returns
    -------
    (M, 2) int array
        (order, subdivisions) per element.
    """
    v = points[triangles]  # (M, 3, 2)
    h = np.max(np.linalg.norm(v - np.roll(v, 1, axis=1), axis=2), axis=1)
    delta = np.abs(np.hypot(v[..., 0], v[..., 1]) - radius).min(axis=1)
    delta = np.maximum(delta - h**2 / (8 * radius), 0.0)
    D = np.sqrt(delta**2 + length**2)
    weight = (length / D) ** 8  # the density there, relative to its peak
    out = np.empty((len(triangles), 2), dtype=np.int64)
    todo = np.ones(len(triangles), dtype=bool)
    for _, order, n in _rule_ladder():
        tau = h / (2 * n * D)
        beta = tau / (1 + np.sqrt(1 + tau**2))
        ok = todo & (QUADRATURE_SAFETY * beta ** (order + 1) * weight <= tol)
        out[ok] = (order, n)
        todo &= ~ok
    out[todo] = (19, MAX_SUBDIVISIONS)
    return out


def potential_bases(skmesh, element, points, triangles, radius: float, length: float,
                    tol: float = QUADRATURE_TOL) -> list:
    """scikit-fem bases of the plate's element, one per quadrature rule in use.

    Parameters
    ----------
    skmesh : skfem.MeshTri
    element : skfem Element
        The plate's own (u, w) element instance (its per-mesh set-up is shared).
    points, triangles, radius, length, tol
        As :func:`element_rules`.

    Returns
    -------
    list of skfem CellBasis
        Each on the elements (``tind``) of one rule; together all elements once.
    """
    from skfem import Basis

    rules = element_rules(points, triangles, radius, length, tol)
    keys, which = np.unique(rules, axis=0, return_inverse=True)
    return [Basis(skmesh, element, quadrature=triangle_rule(int(order), int(n)),
                  elements=np.flatnonzero(which.ravel() == k))
            for k, (order, n) in enumerate(keys)]


def estimate_rim_strength(bending: float, epsilon: float, radius: float, spacing: float,
                          target: float) -> float:
    r"""The first estimate of C_p: the lattice's rule, with the plate's D for kappa.

    A d-cone of deflection epsilon and bending modulus kappa presses on its rim
    with a force per contact vertex of order :math:`f \sim 16\,\kappa\,\epsilon\,a / R`
    (kappa epsilon / R is the scale of the push; 16 a lumps the few vertices
    it is shared over and the lattice's units of length). The potential
    :math:`C_p / d^8` pushes a vertex at stand-off d with :math:`8 C_p / d^9`, so
    the stand-off is d at :math:`C_p = f d^9 / 8`:

    .. math:: C_p^{(0)} = 2\,\kappa\,\max(\epsilon, 10^{-3})\,d^9\,a / R,

    the same number as the lattice's first estimate (its kappa = sqrt3 J / 2 is
    the lattice-equivalent plate's D). It only starts
    :func:`calibrate_rim_strength`: the rule there corrects a factor x in C_p by
    a factor x^(1/9) in the stand-off.

    Parameters
    ----------
    bending : float
        D (energy).
    epsilon : float
        Deflection d / R (dimensionless; floored at 1e-3).
    radius : float
        R (length).
    spacing : float
        Lattice spacing a (length).
    target : float
        The stand-off d to reach (length, in units of a: rim.distance).

    Returns
    -------
    float
        C_p (energy x length^8).
    """
    return 2.0 * bending * max(epsilon, 1e-3) / radius * target**9 * spacing


class Calibration(NamedTuple):
    """:func:`calibrate_rim_strength`'s result (unpacks as the four fields)."""

    C_p: float
    state: Any
    passes: int
    history: list

    @property
    def converged(self) -> bool:
        """Whether the last pass's stand-off was within tolerance."""
        return bool(self.history and self.history[-1]["converged"])


def calibrate_rim_strength(solve: Callable[[float], tuple[Any, float]], C_p0: float,
                           target: float, tol: float = 0.05,
                           max_passes: int = 20) -> Calibration:
    r"""Rescale C_p until the sheet rests ``target`` from the rim circle.

    The lattice's rule (lattice.dcone._retarget): at a fixed load the rim force
    :math:`8 C_p / d^9` on the nearest point balances the same push, so the
    stand-off goes as :math:`d \propto C_p^{1/9}`, and

    .. math:: C_p \leftarrow C_p\,(d_{target} / d_{min})^9

    until :math:`|d_{min} - d_{target}| \le tol\,d_{target}`. Where d goes as
    C_p^beta the relative error shrinks by a factor |1 - 9 beta| per pass (one
    pass settles the exact power law). The passes are the caller's solves,
    each from wherever ``solve`` starts (the previous state, e.g.).

    Parameters
    ----------
    solve : callable
        ``solve(C_p) -> (state, d_min)``: the minimised state at rim strength C_p
        and its smallest distance from the rim circle (length,
        :func:`rim_distance_min`).
    C_p0 : float
        First C_p (e.g. :func:`estimate_rim_strength`).
    target : float
        Stand-off to reach (length; rim.distance).
    tol : float
        Relative tolerance on the stand-off (the lattice's distance_tol).
    max_passes : int
        Solves at most.

    Returns
    -------
    Calibration
        ``(C_p, state, passes, history)``: the C_p of the last solve, its state,
        the number of solves, and per solve a dict ``C_p``, ``d_min``,
        ``converged``; ``.converged`` of the last.

    Raises
    ------
    ValueError
        On a non-positive C_p0, target or tol, or a d_min that is not a positive
        finite number.
    """
    if not (C_p0 > 0 and target > 0 and tol > 0 and max_passes >= 1):
        raise ValueError(f"C_p0 = {C_p0!r}, target = {target!r}, tol = {tol!r} must be > 0 "
                         f"and max_passes = {max_passes!r} >= 1")
    cp, history, state = float(C_p0), [], None
    for _ in range(max_passes):
        state, d = solve(cp)
        d = float(d)
        if not (np.isfinite(d) and d > 0):
            raise ValueError(f"solve({cp!r}) gave a rim distance {d!r}: not a positive number")
        done = abs(d - target) <= tol * target
        history.append(dict(C_p=cp, d_min=d, converged=bool(done)))
        if done:
            break
        cp *= (target / d) ** 9
    else:
        cp = history[-1]["C_p"]  # the C_p of the state returned
    return Calibration(cp, state, len(history), history)


def _sample_points(plate, x: np.ndarray) -> list:
    """(p (2, ...), w (...)) of the deformed surface: at the vertices, then at the
    potential's quadrature points (or, on a penalty plate, the plate's own)."""
    out = [(plate.mesh.points.T + x[plate.u_nodal], x[plate.w_nodal])]
    pot = potential_of(plate, required=False)
    if pot is not None:
        return out + pot.point_values(x)
    u, w = plate.basis.interpolate(x)
    X = np.asarray(plate.basis.global_coordinates())
    return out + [(X + np.asarray(u), np.asarray(w))]


def potential_of(plate, required: bool = True):
    """The plate's :class:`fem.assembly.RimPotential`, or None (or ValueError with
    ``required``) when its rim is the penalty or none."""
    from fem.assembly import RimPotential

    rim = getattr(plate, "rim", None)
    if isinstance(rim, RimPotential):
        return rim
    if required:
        raise ValueError("the plate's rim is not the potential (PlateModel.rim_model = "
                         f"{plate.model.rim_model!r})")
    return None


def rim_distance_min(plate, x: np.ndarray) -> float:
    r"""Smallest distance of the deformed surface from the rim circle.

    :math:`\min \sqrt{(|X + u| - R)^2 + w^2}` over the mesh vertices and the
    quadrature points (the potential's, which are dense near the rim; on a
    penalty plate the plate's own).

    Parameters
    ----------
    plate : fem.plate.FvKPlate
        With ``model.rim_radius`` set.
    x : (N,) array
        State (dofs).

    Returns
    -------
    float
        Length.
    """
    R = plate.model.rim_radius
    if R is None:
        raise ValueError("the plate has no rim (PlateModel.rim_radius is None)")
    return float(min(np.min(np.hypot(np.hypot(p[0], p[1]) - R, w))
                     for p, w in _sample_points(plate, x)))


def _force_density(pot, x: np.ndarray) -> list:
    r"""Per group of the potential: the magnitude |f| (E, Q) of its force per
    reference area :math:`f = -\partial u_{rim} / \partial (u, w)`,
    :math:`|f| = |\phi'|\,|\nabla q| = 8 c q^{-9/2}`, and its z component
    :math:`f_z = 8 c\,w\,q^{-5}` (E, Q) (force / length^2)."""
    out = []
    for p, w in pot.point_values(x):
        rho = np.maximum(np.hypot(p[0], p[1]), pot.rho_min)
        q = (rho - pot.radius) ** 2 + w * w
        out.append((8.0 * pot.density * q**-4.5, 8.0 * pot.density * w * q**-5))
    return out


def potential_contact_height(plate, x: np.ndarray) -> float:
    r"""The rim-force-weighted mean height of the sheet, the lattice's z_contact.

    .. math:: z_c = \frac{\int |f|\,w\,dA}{\int |f|\,dA},\qquad
        |f| = 8\,\frac{C_p}{A_v}\,q^{-9/2},

    the continuum form of the lattice's :math:`\sum_i |f_i| z_i / \sum_i |f_i|`,
    on the potential's quadrature.

    Parameters
    ----------
    plate : fem.plate.FvKPlate
        With ``model.rim_model == "potential"``.
    x : (N,) array

    Returns
    -------
    float
        Length.
    """
    pot = potential_of(plate)
    num = den = 0.0
    for g, (_, w), (f, _) in zip(pot.groups, pot.point_values(x), _force_density(pot, x),
                                 strict=True):
        num += float(np.sum(f * w * g["dx"]))
        den += float(np.sum(f * g["dx"]))
    return num / den


def _azimuth_bins(plate, bins: int | None) -> np.ndarray:
    """Bin edges (rad) over the sheet's azimuths: [0, pi] on a mirror half, else
    [-pi, pi]; ``bins`` of them, default one per rim edge."""
    lo = 0.0 if plate.mesh.is_half else -np.pi
    n = bins if bins is not None else max(len(plate.mesh.rim_edges), 1)
    return np.linspace(lo, np.pi, int(n) + 1)


def rim_reaction_per_azimuth(plate, x: np.ndarray, bins: int | None = None,
                             component: str = "norm") -> tuple[np.ndarray, np.ndarray]:
    r"""The rim's force on the sheet per radian of material azimuth.

    Potential: the force density integrated over the reference radius in each
    azimuth bin, :math:`F(\theta) = \frac{1}{\Delta\theta}\int_{bin} |f|\,dA`
    (``component="z"``: its z component :math:`-\partial u_{rim}/\partial w`).
    Penalty: its line force :math:`k\,(w - h_r)_+` per unit length along the rim
    circle, times R per radian, binned the same way (it acts along -z: "z" is
    its negative). Summed over the bins times their width: the total.

    Parameters
    ----------
    plate : fem.plate.FvKPlate
    x : (N,) array
    bins : int, optional
        Number of equal azimuth bins over the sheet ([0, 180] deg on a mirror
        half, [-180, 180] on a full sheet); default one per rim edge.
    component : {"norm", "z"}

    Returns
    -------
    azimuth_deg : (B,) array
        Bin centres (degrees).
    force_per_radian : (B,) array
        Force per radian (force).
    """
    if component not in ("norm", "z"):
        raise ValueError(f"component must be 'norm' or 'z', got {component!r}")
    edges = _azimuth_bins(plate, bins)
    total = np.zeros(len(edges) - 1)
    pot = potential_of(plate, required=False)
    if pot is not None:
        for g, (f, fz) in zip(pot.groups, _force_density(pot, x), strict=True):
            theta = np.arctan2(g["X"][1], g["X"][0])
            val = (f if component == "norm" else fz) * g["dx"]
            total += np.histogram(theta.ravel(), edges, weights=val.ravel())[0]
    elif getattr(plate, "rim", None) is not None:
        rim = plate.rim
        X = plate.rim_points  # (2, F, Q), on the rim circle
        line = rim.stiffness * rim.gap(x) * rim.ds  # force on each point's share of the rim
        val = line if component == "norm" else -line
        theta = np.arctan2(X[1], X[0])
        total += np.histogram(theta.ravel(), edges, weights=val.ravel())[0]
    return np.degrees(0.5 * (edges[1:] + edges[:-1])), total / np.diff(edges)
