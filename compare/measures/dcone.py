"""The paper's curvature and shape measures of one solved d-cone (Sec. III).

:func:`dcone_measures` turns (reference, deformed, triangles) of any model into
the ``curvature`` block of ``result.json`` and the profile data of the figures.
Regions are defined in material coordinates and scaled with the rim radius
from the paper's values at R = 38 a.
"""

from __future__ import annotations

import numpy as np

from compare.measures.curvature import (
    angle_deficit,
    band_integrals,
    continuum_region_integral,
    curvature_tensor,
    material_polar,
    region_integrals,
    region_loops,
    triangle_areas,
    vertex_areas,
)
from compare.measures.shape import lifted_regions, rim_gap
from dcone.topology import boundary_edges

PAPER_R = 38.0  # the paper's regions below are given at R = 38 a
SECTOR = (5 * np.pi / 6, 7 * np.pi / 6)  # around OP, 5 pi / 6 from the buckled axis
# Half-width c of the rim band r_contact +- c sqrt(h R): the sheet bends over the
# rim in a boundary layer of width ~ sqrt(h R) (a shell's bending layer, where
# the bending stiffness ~ h^2 balances the stretching of a sheet curved on the
# scale R: width^4 ~ h^2 R^2), so with c = 1 the band spans that layer at every
# h and R and its width does not depend on the mesh.
RIM_BAND_HALF_WIDTH = 1.0
# The interior sector band ends at this fraction of the apex's distance to the free
# edge. A free edge carries its own Gaussian curvature, which is not the d-cone's
# compensation: a layer where M_nn = 0 gives K = -(1 + kappa_G/D) kappa_tt^2 -
# kappa_ns^2, and the boundary vertices' deficits (the edge's change of geodesic
# curvature), which the lattice and the plate's P1 surface do not carry alike. The
# paper's sector band (r < 59 s = 1.55 R) runs into both on the paper's sheet (edge
# at R_p sqrt(3)/2 = 1.37 R); stopped at 0.9 of the edge distance it keeps 0.14 R
# (5 a at R = 38) clear of the edge, about the layer's width sqrt(h / |kappa_tt|)
# (kappa_tt ~ epsilon / r) at h/R = 1.3e-3 (docs/models.md, "Thickness scaling").
INTERIOR_FRACTION = 0.9


def paper_regions(s: float) -> dict:
    """The paper's regions scaled by s = R / 38: name -> (r_range, theta_range or None)."""
    return dict(sector_band=((20 * s, 59 * s), SECTOR), core=((0.0, 20 * s), None),
                rim_region=((20 * s, 50 * s), None), edge_region=((50 * s, np.inf), None))


def inscribed_radius(reference, triangles) -> float:
    """The distance from the apex (the material origin) to the sheet's free edge.

    The radius of the largest disk about the apex inside the sheet: R_p sqrt(3)/2
    on the hexagon of side R_p, the radius on a disk (its polygon's, on a mesh).

    Parameters
    ----------
    reference : (N, 2|3) array
        Material positions (a).
    triangles : (M, 3) int array

    Returns
    -------
    float
        The smallest distance (a) from the origin to an edge of one triangle only.
    """
    edges = boundary_edges(np.asarray(triangles))
    ref = np.asarray(reference, dtype=float)[:, :2]
    return _apex_distance(ref[edges[:, 0]], ref[edges[:, 1]])


def _apex_distance(a: np.ndarray, b: np.ndarray) -> float:
    """The smallest distance from the origin to the segments a_i b_i, (B, 2) each."""
    d = b - a
    t = np.clip(-np.einsum("ij,ij->i", a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * d, axis=1)))


def interior_sector_band(s: float, r_edge: float) -> tuple:
    """The sector band inside the sheet: the paper's sector band stopped at
    :data:`INTERIOR_FRACTION` of the apex's distance to the free edge.

    Parameters
    ----------
    s : float
        R / 38.
    r_edge : float
        The apex's distance to the free edge (a), :func:`inscribed_radius`.

    Returns
    -------
    r_range, theta_range : tuple
        r in [20 s, max(20 s, min(59 s, INTERIOR_FRACTION r_edge))) (a), theta in
        :data:`SECTOR` (rad from the buckled axis).
    """
    r_max = max(20 * s, min(59 * s, INTERIOR_FRACTION * r_edge))
    return (20 * s, r_max), SECTOR


def sector_band_interior(deficit, reference, triangles, R, axis_deg) -> dict:
    r"""The sector band inside the sheet (:func:`interior_sector_band`) and its locality.

    .. math::

        \int K = \sum_{i \in S} \delta_i, \qquad \int |K| = \sum_{i \in S} |\delta_i|,
        \qquad \text{locality} = |\int K| / \int |K|

    over the vertices S with 20 s <= r < min(59 s, 0.9 r_edge) and theta in
    [5 pi/6, 7 pi/6] from the buckled axis: the paper's sector band without the
    free edge's own Gaussian curvature (its layer and its boundary deficits).

    Parameters
    ----------
    deficit : (N,) array
        Angle deficits (rad), :func:`compare.measures.curvature.angle_deficit`.
    reference : (N, 2|3) array
        Material positions (a).
    triangles : (M, 3) int array
    R : float
        Rim radius (a); s = R / 38.
    axis_deg : float
        Buckled axis (material polar angle, degrees).

    Returns
    -------
    dict
        ``int_K``, ``int_abs_K`` (dimensionless), ``r_max`` (the band's outer
        radius, a) and ``locality`` (nan for an empty band).
    """
    r_range, th = interior_sector_band(R / PAPER_R, inscribed_radius(reference, triangles))
    reg = region_integrals(deficit, reference, r_range, th, axis_deg)
    return dict(int_K=reg["int_K"], int_abs_K=reg["int_abs_K"], r_max=float(r_range[1]),
                locality=locality(reg))


def locality(region: dict) -> float:
    """The locality ratio |int K| / int |K| of a region integral (nan if int |K| = 0).

    Parameters
    ----------
    region : dict
        ``int_K`` and ``int_abs_K`` (:func:`compare.measures.curvature.region_integrals`).

    Returns
    -------
    float
        0 when the region's positive and negative K cancel, 1 when K has one sign.
    """
    return abs(region["int_K"]) / region["int_abs_K"] if region["int_abs_K"] else float("nan")


def K0(epsilon: float, R: float) -> float:
    """K0 = (epsilon / (R sqrt(1 + epsilon^2)))^2: C_tt^2 of the ideal cone at the rim."""
    return float((epsilon / (R * np.sqrt(1 + epsilon**2))) ** 2)


def profile_along(reference, deformed, direction_deg, half_width=0.5, r_min=0.0):
    """Heights along a material ray: vertices within ``half_width`` of the ray.

    Returns
    -------
    r, rho, z : arrays
        Material radius, deformed horizontal distance and height, sorted by r.
    """
    d = np.radians(direction_deg)
    u = np.array([np.cos(d), np.sin(d)])
    ref = np.asarray(reference)[:, :2]
    along = ref @ u
    perp = np.abs(ref @ np.array([-u[1], u[0]]))
    sel = (perp <= half_width) & (along >= r_min)
    order = np.argsort(along[sel])
    x = np.asarray(deformed)[sel][order]
    return along[sel][order], np.hypot(x[:, 0], x[:, 1]), x[:, 2]


def _pair(d):
    """``int_K`` and ``int_abs_K`` of a region integral."""
    return {"int_K": d["int_K"], "int_abs_K": d["int_abs_K"]}


def _op_profile(ref, x, axis, R):
    """The profile along OP (5 pi / 6 from the buckled axis), its straight-line
    fit beyond 0.1 R and the core radius: where the fitted cone meets the
    rounded tip's height, r_core = |z_fit(0) - z(0)| / |slope|.

    Returns
    -------
    dict
        ``r``, ``rho``, ``z`` (:func:`profile_along`), ``slope``, ``intercept``,
        ``residual`` (z minus the fit) and ``core_radius``.
    """
    r_op, rho_op, z_op = profile_along(ref, x, axis + 150.0)
    fit = r_op >= 0.1 * R
    slope, icpt = np.polyfit(rho_op[fit], z_op[fit], 1) if fit.sum() >= 3 else (np.nan, np.nan)
    resid = z_op - (slope * rho_op + icpt)
    z_tip = x[np.argmin(np.hypot(ref[:, 0], ref[:, 1])), 2]
    core_radius = float(abs(icpt - z_tip) / abs(slope)) if np.isfinite(slope) and slope else \
        float("nan")
    return dict(r=r_op, rho=rho_op, z=z_op, slope=slope, intercept=icpt, residual=resid,
                core_radius=core_radius)


def _rim_vertices(x, r, th, R, epsilon, contact_side):
    """The contacting rim: per contact azimuth bin, the vertex of smallest rim gap."""
    gap = rim_gap(x, R)
    near = np.abs(r - R * np.sqrt(1 + epsilon**2)) <= 3.0
    cand = np.flatnonzero(near & contact_side)
    nb = max(24, int(2 * np.pi * R / 1.5))
    phi = np.mod(th[cand], 2 * np.pi)
    b = np.minimum((phi / (2 * np.pi) * nb).astype(int), nb - 1)
    best = {}
    for i, bi in zip(cand, b, strict=True):
        if bi not in best or gap[i] < gap[best[bi]]:
            best[bi] = i
    return np.array(sorted(best.values()), dtype=int)


def rim_band(deficit, area, r, contact_side, r_contact, half_width) -> dict:
    r"""Mean Gaussian curvature of the contacting rim band, from the angle deficits.

    .. math::

        \bar K_{\rm band} = \frac{\sum_{i \in B} \delta_i}{\sum_{i \in B} A_i},
        \qquad B = \{i : |r_i - r_c| \le w,\ i \text{ on the contacting side}\}

    The deficits are exact integrals of K over the vertices' cells on any
    triangulation, so the ratio is the area mean of K over the band's cells:
    the same quantity on the lattice and on an irregular plate mesh, and
    convergent under refinement where one vertex's delta_i / A_i is not.

    Parameters
    ----------
    deficit, area : (N,) arrays
        Angle deficits delta_i (rad) and reference vertex areas A_i (a^2).
    r : (N,) array
        Material radius of the vertices (a).
    contact_side : (N,) bool array
        Vertices at the azimuths that rest on the rim.
    r_contact : float
        Contact radius r_c (a); nan gives an empty band.
    half_width : float
        w (a).

    Returns
    -------
    dict
        ``K`` (1/a^2; nan for an empty band) and ``vertices`` (the size of B).
    """
    band = contact_side & (np.abs(r - r_contact) <= half_width)
    a = float(area[band].sum())
    return dict(K=float(deficit[band].sum()) / a if a > 0 else float("nan"),
                vertices=int(band.sum()))


def _interior_fields(band: dict) -> dict:
    """The curvature block's fields of :func:`sector_band_interior`'s ``band``:
    ``sector_band_interior`` {``int_K``, ``int_abs_K``}, ``sector_band_interior_r_max``
    (a) and ``locality_sector_interior``."""
    return dict(sector_band_interior=_pair(band), sector_band_interior_r_max=band["r_max"],
                locality_sector_interior=band["locality"])


def _scaled_measures(deficit, area, r, contact_side, curv, R, thickness, contact_gap) -> dict:
    """The lattice-unit measures also over R and over sqrt(h R), and the rim band.

    ``curv`` is the curvature block so far (``r_contact``, ``core_radius``,
    ``negative_band_width``, ``K0``); ``contact_gap`` the lift-off threshold of
    :func:`compare.measures.shape.lifted_regions` (a). Without ``thickness``
    the fields that need h are None.
    """
    out = dict(K_rim_band=None, K_rim_band_over_K0=None, K_rim_band_width=None,
               K_rim_band_vertices=None, r_contact_over_R=curv["r_contact"] / R,
               negative_band_width_over_sqrt_hR=None,
               core_radius_over_R=curv["core_radius"] / R,
               lift_threshold_over_R=float(contact_gap) / R)
    if thickness is None:
        return out
    if not thickness > 0:
        raise ValueError(f"thickness must be positive, got {thickness!r}")
    ell = float(np.sqrt(thickness * R))
    w = RIM_BAND_HALF_WIDTH * ell
    band = rim_band(deficit, area, r, contact_side, curv["r_contact"], w)
    k0 = curv["K0"]
    out.update(K_rim_band=band["K"], K_rim_band_over_K0=band["K"] / k0 if k0 > 0 else
               float("nan"), K_rim_band_width=2.0 * w, K_rim_band_vertices=band["vertices"],
               negative_band_width_over_sqrt_hR=curv["negative_band_width"] / ell)
    return out


def _negative_band(K, r, side, band_width, r_contact):
    """The radial K profile over the contacting side and the width of its
    negative run nearest the contact radius (nan if none).

    Returns
    -------
    profile : (nrb,) array
        Mean K per radial bin of ``band_width`` (nan where empty).
    width : float
    """
    rb = np.floor(r[side] / band_width).astype(int)
    nrb = rb.max() + 1 if len(rb) else 1
    cnt = np.bincount(rb, minlength=nrb)
    Kprof = np.divide(np.bincount(rb, K[side], minlength=nrb), cnt, out=np.full(nrb, np.nan),
                      where=cnt > 0)
    rc_bin = int(r_contact // band_width) if np.isfinite(r_contact) else None
    neg_width = float("nan")
    if rc_bin is not None and rc_bin < nrb:
        # nearest negative bin to the contact radius, then its run
        negs = np.flatnonzero(Kprof < 0)
        if len(negs):
            c0 = negs[np.argmin(np.abs(negs - rc_bin))]
            lo = hi = c0
            while lo - 1 >= 0 and Kprof[lo - 1] < 0:
                lo -= 1
            while hi + 1 < nrb and Kprof[hi + 1] < 0:
                hi += 1
            neg_width = float((hi - lo + 1) * band_width)
    return Kprof, neg_width


def _rim_curvature_ratio(ct, cr, cth, r_contact, half_ap) -> float:
    """Mean C_rr over mean C_tt of scheme 1's triangles within 1 of the contact
    radius on the contacting side (nan if there are none)."""
    rim_tri = (np.abs(cr - r_contact) <= 1.0) & (np.abs(cth) > half_ap + np.radians(5.0)) & \
        np.isfinite(ct["K"])
    return float(np.mean(ct["C_rr"][rim_tri]) / np.mean(ct["C_tt"][rim_tri])) \
        if rim_tri.any() else float("nan")


def _scheme1_bands(ct, cr, ref, tri, r, deficit, area, band_width, s):
    """Scheme agreement, band by band: int_j K from the deficits against the sum
    over the band's triangles of K_scheme1 x area (both exact for a smooth K at
    lattice resolution; scheme 1 fails where curvature ~ 1/a).

    Returns
    -------
    b1, bd : (nj,) arrays
        Per-band integrals of scheme 1 and of the deficits.
    agreement : dict
        Relative L1 disagreement inside and outside the core (None where no band
        is fully covered by scheme-1 patches).
    """
    tri_area = triangle_areas(ref, tri)
    good = np.isfinite(ct["K"])
    jt = np.floor(cr[good] / band_width).astype(int)
    jv = np.floor(r / band_width).astype(int)
    nj = max(jt.max(initial=0), jv.max(initial=0)) + 1
    b1 = np.bincount(jt, ct["K"][good] * tri_area[good], minlength=nj)
    bd = np.bincount(jv, deficit, minlength=nj)
    covered = np.bincount(jt, tri_area[good], minlength=nj) / np.maximum(
        np.bincount(jv, area, minlength=nj), 1e-300)
    full = covered > 0.95  # bands whose triangles all have a scheme-1 patch

    def agreement(mask):
        m = mask & full
        if not m.any():
            return None
        return float(np.sum(np.abs(b1[m] - bd[m])) / max(np.sum(np.abs(bd[m])), 1e-300))

    jr = (np.arange(nj) + 0.5) * band_width
    return b1, bd, dict(core=agreement(jr < 20 * s), outside_core=agreement(jr >= 20 * s))


def _scheme1_vertex_K(ct, tri, n):
    """Scheme 1's K per vertex: the mean over its triangles with a finite K (nan if none)."""
    good = np.isfinite(ct["K"])
    k1 = np.zeros(n)
    n1 = np.zeros(n)
    for c in range(3):
        np.add.at(k1, tri[good, c], ct["K"][good])
        np.add.at(n1, tri[good, c], 1.0)
    return np.divide(k1, n1, out=np.full(n, np.nan), where=n1 > 0)


def dcone_measures(reference, deformed, triangles, R, epsilon, band_width=1.0,
                   pointwise_K=None, lift=None, thickness=None) -> dict:
    """All curvature and shape measures of a solved d-cone.

    Parameters
    ----------
    reference, deformed : (N, 3) arrays
    triangles : (M, 3) int array
    R : float
        Rim radius.
    epsilon : float
        Measured deflection (for K0).
    band_width : float
        Width of the bands A_j (the paper: one lattice spacing).
    pointwise_K : (N,) array, optional
        A pointwise K per vertex for K_rim, the radial profile and the negative
        band (the FEM's continuum field: deficit / area is O(1) wrong pointwise
        on irregular meshes); default deficit / vertex area. Region and band
        integrals always use the deficits.
    lift : float, optional
        Absolute lift-off threshold above the smallest rim gap, for
        :func:`compare.measures.shape.lifted_regions` (default: its relative 1.5 x form,
        the lattice's; a penalty-contact plate needs the absolute one, 0.5 a).
    thickness : float, optional
        Sheet thickness h (a), for :func:`rim_band` (r_contact +- sqrt(h R)) and
        the widths over sqrt(h R); None: those fields are None.

    Returns
    -------
    dict
        ``curvature`` (the result.json block), ``profile_slope_OP``,
        ``aperture_deg``, ``lifted_regions``, ``buckled_axis_deg``, and
        ``fields`` (per-vertex ``deficit``, ``K``; OP profile arrays) for figures.
    """
    ref = np.asarray(reference, dtype=float)
    x = np.asarray(deformed, dtype=float)
    tri = np.asarray(triangles)
    s = R / PAPER_R
    lr = lifted_regions(ref, x, R, lift=lift)
    axis = 0.0 if lr["axis_deg"] is None else lr["axis_deg"]
    deficit = angle_deficit(ref, x, tri)
    area = vertex_areas(ref, tri)
    K = deficit / area if pointwise_K is None else np.asarray(pointwise_K, dtype=float)
    k0 = K0(epsilon, R)
    r, th = material_polar(ref, axis)
    regions = {k: region_integrals(deficit, ref, rr, th, axis)
               for k, (rr, th) in paper_regions(s).items()}
    sector = regions["sector_band"]
    bands = band_integrals(deficit, ref, band_width)
    op = _op_profile(ref, x, axis, R)

    half_ap = np.radians(lr["aperture_deg"]) / 2 if lr["count"] else 0.0
    contact_side = np.abs(th) > half_ap + np.radians(5.0)
    rim_vertices = _rim_vertices(x, r, th, R, epsilon, contact_side)
    K_rim = float(np.mean(K[rim_vertices])) if len(rim_vertices) else float("nan")
    r_contact = float(np.mean(r[rim_vertices])) if len(rim_vertices) else float("nan")
    Kprof, neg_width = _negative_band(K, r, contact_side & (r > 0), band_width, r_contact)

    # scheme 1 and the ratio C_rr / C_tt at the contacting rim
    ct = curvature_tensor(ref, x, tri)
    cr, cth = material_polar(ct["centroid"], axis)
    crr_ctt = _rim_curvature_ratio(ct, cr, cth, r_contact, half_ap)
    b1, bd, agreement = _scheme1_bands(ct, cr, ref, tri, r, deficit, area, band_width, s)

    curvature = dict(
        deficit_sum=float(deficit.sum()),
        K0=k0,
        K_rim=K_rim,
        K_rim_over_K0=K_rim / k0 if k0 > 0 else float("nan"),
        r_contact=r_contact,
        rim_points=int(len(rim_vertices)),
        sector_band=_pair(sector),
        core=_pair(regions["core"]),
        rim_region=_pair(regions["rim_region"]),
        edge_region=_pair(regions["edge_region"]),
        bands=[{"j": d["j"], "int_K": d["int_K"], "int_abs_K": d["int_abs_K"]} for d in bands],
        Crr_over_Ctt_rim=crr_ctt,
        negative_band_width=neg_width,
        core_radius=op["core_radius"],
        locality_sector=locality(sector),
        **_interior_fields(sector_band_interior(deficit, ref, tri, R, axis)),
        scheme1_vs_deficit=agreement,
        regions_scaled_by=s,
    )
    curvature.update(_scaled_measures(deficit, area, r, contact_side, curvature, R, thickness,
                                      lr["contact_gap"]))
    return dict(
        curvature=curvature,
        profile_slope_OP=float(op["slope"]),
        aperture_deg=float(lr["aperture_deg"]),
        lifted_regions=int(lr["count"]),
        buckled_axis_deg=lr["axis_deg"],
        takeoff_deg=lr["takeoff_deg"],
        fields=dict(deficit=deficit, K=K, K_scheme1=_scheme1_vertex_K(ct, tri, len(ref)),
                    bands_scheme1=b1, bands_deficit=bd,
                    op_r=op["r"], op_rho=op["rho"], op_z=op["z"],
                    op_residual=op["residual"], op_fit=(float(op["slope"]), float(op["intercept"])),
                    radial_K=Kprof, radial_width=band_width),
    )


def region_sums(reference, triangles, int_K, int_abs_K, R, axis_deg) -> dict:
    """The paper's sector, core and rim regions summed over per-triangle integrals.

    Each triangle counts in a region by its material centroid (the selection
    :func:`continuum_region_integrals` uses for int |K|). Cheaper than the
    boundary form of int K, and the same limit under refinement: the adaptive
    plate's stopping test (:func:`fem.dcone.solve_dcone`'s ``quantities``).

    Parameters
    ----------
    reference : (N, 2|3) array
    triangles : (M, 3) int array
    int_K, int_abs_K : (M,) arrays
        int K dA and int |K| dA over each triangle.
    R : float
        Rim radius (regions scale with R / 38).
    axis_deg : float
        Buckled axis (material polar angle, degrees).

    Returns
    -------
    dict
        ``sector_band``, ``core``, ``rim_region`` each {``int_K``, ``int_abs_K``}.
    """
    named = {k: v for k, v in paper_regions(R / PAPER_R).items()
             if k in ("sector_band", "core", "rim_region")}
    ik = _centroid_sums(int_K, reference, triangles, named, axis_deg)
    iabs = _centroid_sums(int_abs_K, reference, triangles, named, axis_deg)
    return {k: {"int_K": ik[k], "int_abs_K": iabs[k]} for k in named}


def _centroid_sums(values, reference, triangles, regions: dict, axis_deg) -> dict:
    """Per-triangle ``values`` summed over each region (name -> (r_range,
    theta_range)), a triangle counting by its material centroid."""
    cen = np.asarray(reference, dtype=float)[np.asarray(triangles)][..., :2].mean(axis=1)
    return {k: region_integrals(values, cen, rr, th, axis_deg)["int_K"]
            for k, (rr, th) in regions.items()}


def continuum_region_integrals(slope, R, axis_deg, outline, reference=None, triangles=None,
                               abs_K=None, band_width=1.0, spacing=0.05):
    """The paper's region and band integrals of a continuum K = det grad grad w.

    ``int_K`` comes from the slope field on each region's exact boundary
    (:func:`compare.measures.curvature.gauss_map_area`); ``int_abs_K``, which has no
    boundary form, sums per-triangle integrals ``abs_K`` by material centroid.

    Parameters
    ----------
    slope : callable
        (n, 2) material points -> (n, 2) slopes grad w.
    R : float
        Rim radius (regions scale with R / 38).
    axis_deg : float
        Buckled axis (material polar angle, degrees).
    outline : (m, 2) array
        The sheet's convex outline, counter-clockwise.
    reference, triangles, abs_K : arrays, optional
        Mesh (N, 2|3), (M, 3) and int |K| per triangle (M,).
    band_width : float
        Width of the bands A_j (a).
    spacing : float
        Boundary sampling distance (a).

    Returns
    -------
    dict
        ``sector_band``, ``core``, ``rim_region``, ``edge_region`` and
        ``sector_band_interior`` (:func:`interior_sector_band` at the outline's
        inscribed radius) each {``int_K``, ``int_abs_K``}; ``bands`` [{``j``,
        ``int_K``, ``int_abs_K``}] out to the outline's inscribed radius;
        ``boundary_form`` = True.

    Notes
    -----
    The lattice's deficits of boundary vertices also carry the change of the
    free edge's geodesic curvature; the continuum int K over a region that meets
    the edge (the sector band, the edge region) is the area part only.
    """
    outline = np.asarray(outline, dtype=float)
    named = paper_regions(R / PAPER_R)
    # bands A_j = [(j - 1) w, j w) out to the inscribed radius: differences of disks
    inscribed = _apex_distance(outline[:, :2], np.roll(outline, -1, axis=0)[:, :2])
    nb = int(np.floor(inscribed / band_width))
    # the sector band inside the sheet last, after the paper's regions and the disks
    named_all = dict(named, sector_band_interior=interior_sector_band(R / PAPER_R, inscribed))
    shapes = [region_loops(rr, th, axis_deg, outline, spacing) for rr, th in named.values()] + \
        [region_loops((0.0, j * band_width), None, axis_deg, outline, spacing)
         for j in range(1, nb + 1)] + \
        [region_loops(*named_all["sector_band_interior"], axis_deg, outline, spacing)]
    ik = continuum_region_integral(slope, shapes)
    disk = np.concatenate([[0.0], ik[len(named):-1]])
    if abs_K is None:
        abs_region, abs_band = dict.fromkeys(named_all), {}
    else:
        # |K| per triangle, counted at its material centroid with the lattice's selections
        cen = np.asarray(reference, dtype=float)[np.asarray(triangles)][..., :2].mean(axis=1)
        abs_region = _centroid_sums(abs_K, reference, triangles, named_all, axis_deg)
        abs_band = {b["j"]: b["int_K"] for b in band_integrals(abs_K, cen, band_width)}
    out = {k: {"int_K": float(ik[i]), "int_abs_K": abs_region[k]}
           for i, k in enumerate(named)}
    out["sector_band_interior"] = {"int_K": float(ik[-1]),
                                   "int_abs_K": abs_region["sector_band_interior"]}
    out["bands"] = [{"j": j, "int_K": float(disk[j] - disk[j - 1]),
                     "int_abs_K": abs_band.get(j, 0.0) if abs_K is not None else None}
                    for j in range(1, nb + 1)]
    out["boundary_form"] = True
    return out
