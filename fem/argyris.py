r"""The Argyris triangle (quintic, C¹) with a vectorised, well-conditioned basis.

scikit-fem's :class:`skfem.ElementTriArgyris` builds each triangle's basis from
monomials in global coordinates, inverting a 21 × 21 Vandermonde matrix per
triangle, and evaluates it with a Python loop over basis functions, monomials
and derivatives: ~6 ms per triangle (a 6,000-triangle d-cone mesh: 40 s before
the first Newton step), and a Vandermonde matrix of x⁵ at |x| ~ 60 with
elements of size 0.01 is ill-conditioned. Here the monomials are in the
triangle's own scaled coordinates ξ = (x − c)/s (c its centroid, s its longest
edge), so every local matrix is O(1), and all triangles are set up and
evaluated at once. The degrees of freedom are scikit-fem's, with its signs
(vertex values, gradients and Hessians; the normal slope at each edge midpoint,
normals oriented from the lower to the higher vertex index, outward on the
boundary), so the element is a drop-in replacement
(tests/test_fem_argyris.py: equal to scikit-fem's to round-off, C¹ across edges).
"""

from __future__ import annotations

import numpy as np
from skfem import ElementTriArgyris
from skfem.element.discrete_field import DiscreteField

# the 21 monomials xi^a eta^b, a + b <= 5
_POWERS = np.array([(a, b) for a in range(6) for b in range(6) if a + b <= 5])


def _falling(a, d):
    """a (a - 1) ... (a - d + 1): the factor d^d/dx^d x^a = _falling(a, d) x^(a-d)."""
    return float(np.prod(np.arange(a, a - d, -1))) if d else 1.0


def _monomials(xi, eta, dx=0, dy=0):
    """d^(dx+dy) / dxi^dx deta^dy of every monomial: (21, ...) for xi, eta (...)."""
    px, py = [np.ones_like(xi)], [np.ones_like(eta)]
    for _ in range(5):  # integer powers by products: cheaper than **
        px.append(px[-1] * xi)
        py.append(py[-1] * eta)
    out = np.zeros((len(_POWERS),) + np.shape(xi))
    for m, (a, b) in enumerate(_POWERS):
        if a >= dx and b >= dy:
            out[m] = (_falling(a, dx) * _falling(b, dy)) * px[a - dx] * py[b - dy]
    return out


# derivative orders (dx, dy) of the six vertex dofs, in scikit-fem's order
_VERTEX_DERIVS = [(0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2)]
# the local edges (vertex pairs) of the three midpoint dofs, as scikit-fem numbers them
_EDGES = [(0, 1), (1, 2), (0, 2)]


def argyris_coefficients(mesh):
    """Monomial coefficients of every triangle's 21 basis functions.

    Parameters
    ----------
    mesh : skfem.MeshTri
        Its triangles' vertex indices sorted (scikit-fem sorts them).

    Returns
    -------
    coef : (E, 21, 21) array
        ``coef[e, m, i]``: basis function i of triangle e is
        sum_m coef[e, m, i] * xi^a_m eta^b_m, with xi = (x - centre) / scale.
    centre : (2, E) array
    scale : (E,) array
    """
    p, t = mesh.p, mesh.t
    v = p[:, t]  # (2, 3, E)
    centre = v.mean(axis=1)
    edge_len = np.linalg.norm(v - np.roll(v, 1, axis=1), axis=0)  # (3, E)
    scale = edge_len.max(axis=0)
    ne = t.shape[1]
    V = np.empty((ne, 21, 21))
    rowscale = np.empty((ne, 21))
    for k in range(3):
        xi, eta = (v[:, k] - centre) / scale
        for j, (dx, dy) in enumerate(_VERTEX_DERIVS):
            V[:, 6 * k + j, :] = _monomials(xi, eta, dx, dy).T
            rowscale[:, 6 * k + j] = scale ** -(dx + dy)
    boundary = np.zeros(mesh.facets.shape[1], dtype=bool)
    boundary[mesh.boundary_facets()] = True
    for j, (a, b) in enumerate(_EDGES):
        d = v[:, a] - v[:, b]
        n = np.array([d[1], -d[0]]) / np.linalg.norm(d, axis=0)
        mid = 0.5 * (v[:, a] + v[:, b])
        # outward on the boundary, as scikit-fem flips it there
        out = np.einsum("ie,ie->e", n, mid - centre) < 0
        flip = boundary[mesh.t2f[j]] & out
        n[:, flip] *= -1
        xi, eta = (mid - centre) / scale
        V[:, 18 + j, :] = (n[0][:, None] * _monomials(xi, eta, 1, 0).T
                           + n[1][:, None] * _monomials(xi, eta, 0, 1).T)
        rowscale[:, 18 + j] = 1.0 / scale
    # the dof rows carry 1/s^k; V = diag(rowscale) V', so inv(V) = inv(V') diag(1/rowscale)
    coef = np.linalg.inv(V) / rowscale[:, None, :]
    return coef, centre, scale


class ArgyrisElement(ElementTriArgyris):
    """:class:`skfem.ElementTriArgyris` with the basis of :func:`argyris_coefficients`.

    One instance per mesh (it caches the mesh's coefficients, as scikit-fem's
    global elements do).
    """

    _coef = None
    _cache = None

    def gbasis(self, mapping, X, i, tind=None):
        mesh = mapping.mesh
        if self._coef is None:
            self._coef = argyris_coefficients(mesh)
        coef, centre, scale = self._coef
        # a Basis asks for all 21 functions at the same points: evaluate the
        # monomials once per (X, tind)
        if self._cache is None or self._cache[0] is not X or self._cache[1] is not tind:
            key = tind
            if tind is None:
                tind = np.arange(mesh.t.shape[1])
            x = mapping.F(X, tind=tind)  # (2, nt, Q)
            s = scale[tind][:, None]
            xi = (x[0] - centre[0, tind][:, None]) / s
            eta = (x[1] - centre[1, tind][:, None]) / s
            c = coef[tind]  # (nt, 21 monomials, 21 functions)
            # every function's value and derivatives at once: (6, 21, nt, Q)
            funcs = np.array([np.einsum("emi,meq->ieq", c, _monomials(xi, eta, *d),
                                        optimize=True) for d in _VERTEX_DERIVS])
            self._cache = (X, key, funcs, s)
        f, s = self._cache[2][:, i], self._cache[3]
        if i == len(_POWERS) - 1:
            self._cache = None  # the last function served: do not keep 21 x 6 arrays
        grad = np.array([f[1], f[2]]) / s
        hess = np.array([[f[3], f[4]], [f[4], f[5]]]) / s**2
        return (DiscreteField(value=f[0], grad=grad, hess=hess),)
