"""Gaussian curvature of the plate's deflection field, made fit for region integrals.

Morley's det(grad grad w) is piecewise constant and misses the distributional
part that the element's slope jumps carry, so its region integrals do not
converge with the mesh (measured: the paper d-cone's sector-band integral kept
moving 15 % per refinement). Here the slope field is first recovered as a
continuous P2 vector field g ~ grad w (L2 projection), and

    K_h = det(grad g) = g1,x g2,y - g1,y g2,x                  (1/a^2)

is integrated element by element. K_h is the Jacobian of the (recovered) slope
map, so its integral over any union of triangles is the signed area swept by g
along the union's boundary: a boundary quantity with no distributional part,
the continuum counterpart of the discrete Gauss-Bonnet property of angle
deficits. In the FvK (small-slope) geometry det grad grad w is the Gaussian
curvature of the deformed metric (the in-plane displacement drops out).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def recovered_slope(plate, x: np.ndarray):
    """L2 projection of the slope grad w (Morley's: discontinuous) onto continuous P2 vectors.

    Parameters
    ----------
    plate : fem.plate.FvKPlate
    x : (N,) array
        All plate dofs.

    Returns
    -------
    basis : skfem.Basis
        The P2 vector basis of g, on the plate's quadrature (order 6 with P3, 4 with P2).
    g : (Ng,) array
        Its dofs.
    """
    from skfem import Basis, BilinearForm, ElementTriP2, ElementVector, LinearForm
    from skfem.helpers import dot

    from dcone.linalg import factorize
    from fem.points import component_basis

    bw = component_basis(plate.basis, 1)
    iw = plate.basis.split_indices()[1]
    # g on the plate's own quadrature points (exact for the mass matrix and the
    # load with both P2 and P3 plates), so the Morley slope is used as it is
    gb = Basis(plate.skmesh, ElementVector(ElementTriP2()), quadrature=(bw.X, bw.W))
    wq = bw.interpolate(x[iw]).grad  # (2, E, Q)

    @BilinearForm
    def mass(u, v, _):
        return dot(u, v)

    @LinearForm
    def load(v, p):
        return dot(p["s"], v)

    M = sp.csr_matrix(mass.assemble(gb))
    b = load.assemble(gb, s=wq)
    g = np.zeros(gb.N)
    free = np.ones(gb.N, dtype=bool)
    if plate.mesh.is_half:
        # mirror about y = 0: the normal slope g_2 vanishes on the line, as the
        # exact one does; unconstrained, the line would add a spurious Gauss-map area
        sd = gb.get_dofs(plate.facets_of(plate.mesh.symmetry_edges))
        free[np.concatenate([sd.nodal["u^2"], sd.facet["u^2"]])] = False
    Mf = M[free][:, free]
    g[free] = factorize(Mf, require_pd=True).solve(b[free])
    return gb, g


def slope_map_curvature(plate, x: np.ndarray) -> dict:
    """Per-triangle integrals of K_h = det(grad g) of the recovered slope.

    Parameters
    ----------
    plate : fem.plate.FvKPlate
    x : (N,) array

    Returns
    -------
    dict
        ``int_K`` (M,): the exact integral of K_h over each triangle (K_h is a
        quadratic there, the rule is exact); ``int_abs_K`` (M,): that of |K_h|
        (order-6 rule); ``K_mean`` (M,): int_K / area; ``K_vertex`` (N_v,): K_h at
        the mesh vertices (mean over the incident triangles, for maps);
        ``slope``: :func:`slope_sampler` of the same recovered field.
    """
    gb, g = recovered_slope(plate, x)
    dg = gb.interpolate(g).grad  # (2, 2, E, Q): dg[i, j] = d g_i / d x_j
    K = dg[0, 0] * dg[1, 1] - dg[0, 1] * dg[1, 0]
    dx = gb.dx  # (E, Q) quadrature weights x Jacobian
    int_K = np.sum(K * dx, axis=1)
    int_abs = np.sum(np.abs(K) * dx, axis=1)
    area = dx.sum(axis=1)
    # vertex values: det(grad g) at each triangle's corners, averaged per vertex
    from skfem import Basis

    corners = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # P1 reference vertices
    dgc = Basis(gb.mesh, gb.elem, quadrature=(corners, np.ones(3) / 6)).interpolate(g).grad
    Kc = dgc[0, 0] * dgc[1, 1] - dgc[0, 1] * dgc[1, 0]  # (E, 3)
    tri = plate.skmesh.t.T
    Kv = np.bincount(tri.ravel(), Kc.ravel(), minlength=plate.skmesh.p.shape[1])
    Kv /= np.maximum(np.bincount(tri.ravel(), minlength=len(Kv)), 1)
    return dict(int_K=int_K, int_abs_K=int_abs, K_mean=int_K / area,
                K_vertex=Kv, slope=slope_sampler(plate, x, (gb, g)))



def slope_sampler(plate, x: np.ndarray, recovered=None):
    """A callable giving the recovered slope g ~ grad w at material points.

    On a mirror half-sheet (``plate.mesh.symmetry_edges``) the points with y < 0
    are evaluated at their mirror image, with g_2 -> -g_2 (w(x, -y) = w(x, y)).

    ``recovered`` = (basis, dofs) from :func:`recovered_slope` skips the projection.

    Returns
    -------
    callable
        ``slope(points)`` with points (n, 2) -> (n, 2).
    """
    from fem.points import field_at

    gb, g = recovered_slope(plate, x) if recovered is None else recovered
    f = field_at(gb, g, plate.mesh.is_half)

    def slope(points):
        # points on the outline: nudge inwards so the element finder sees them
        return f((1 - 1e-9) * np.asarray(points, dtype=float).T).T

    return slope

