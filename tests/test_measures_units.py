"""The rim band K_rim_band and the measures in units of R and sqrt(h R)
(:func:`compare.measures.dcone.dcone_measures`) on synthetic surfaces.

The surface of known K is a spherical cap of radius rho drawn by Lambert's
equal-area map (material radius r -> polar angle phi = 2 arcsin(r / 2 rho)):
the map keeps areas, so the deficits of any set of vertices over its reference
area tend to K = 1 / rho^2 exactly, whichever vertices the band picks. The cap
rests on the rim circle with a stand-off, all round (no lifted region). The
ideal d-cone (:func:`ideal.ideal_surface`) is an exact isometry with K = 0 off
the apex: there the band's mean measures the definition's bias.

Measured (the asserts below leave a margin), relative error of K_rim_band
against 1 / rho^2 (R = 20, rho = 60, h = 0.5):

- lattice, a = 2, 1, 0.5: 4.8e-5, 1.2e-5, 3.0e-6 (order 2; the nearest-vertex
  K_rim converges alike on the regular lattice);
- gmsh disk (the plate's mesher, R = 17), sizes 2/0.7, 1/0.35, 0.5/0.175
  (bulk/rim): 4.8e-3, 1.3e-3, 4.5e-4 (1.4e-4 at 0.25/0.0875), while the
  nearest-vertex K_rim is off by 3.0e-2, 1.4e-1, 3.6e-3 (5.7e-3), without a
  trend, and the pointwise deficit / area over the band by 10, 7.0, 6.2
  (4.9) % rms (its grading softens as the sizes shrink; it does not tend to 0
  on an irregular mesh).
"""

from __future__ import annotations

import numpy as np
import pytest

import lattice
from compare.measures.curvature import angle_deficit, vertex_areas
from compare.measures.dcone import dcone_measures, rim_band
from compare.measures.shape import lifted_regions

R, RHO, STANDOFF, EPS, H = 20.0, 60.0, 1.0, 0.1, 0.5
K_CAP = 1.0 / RHO**2
SIDE = 30.0  # hexagon side (a) of the lattice tests, at every resolution

# the dimensionless fields of the contract that do not depend on the mesh's unit
DIMENSIONLESS = ("K_rim_band_over_K0", "r_contact_over_R", "negative_band_width_over_sqrt_hR",
                 "core_radius_over_R", "lift_threshold_over_R", "K_rim_over_K0")


def spherical_cap(reference, R, rho, standoff):
    """Lambert's equal-area map of the flat sheet onto a sphere of radius ``rho``
    that passes ``standoff`` above the rim circle (radius R, z = 0).

    Returns
    -------
    (N, 3) array
        Deformed positions; K = 1 / rho^2 and the map keeps areas.
    """
    ref = np.asarray(reference, dtype=float)
    r = np.hypot(ref[:, 0], ref[:, 1])
    th = np.arctan2(ref[:, 1], ref[:, 0])
    phi = 2.0 * np.arcsin(r / (2.0 * rho))
    zc = -np.sqrt((rho - standoff) ** 2 - R**2)  # the rim circle lies standoff inside
    return np.column_stack([rho * np.sin(phi) * np.cos(th), rho * np.sin(phi) * np.sin(th),
                            rho * np.cos(phi) + zc])


def as3(points):
    """(N, 2) -> (N, 3) with z = 0."""
    p = np.asarray(points, dtype=float)
    return p if p.shape[1] == 3 else np.column_stack([p, np.zeros(len(p))])


def cap_errors(ref, tri, R):
    """Relative errors against 1 / rho^2 of K_rim_band, of the nearest-vertex
    K_rim and (rms) of the pointwise deficit / area over the band's vertices."""
    m = dcone_measures(ref, spherical_cap(ref, R, RHO, STANDOFF), tri, R, EPS, thickness=H)
    c = m["curvature"]
    assert m["lifted_regions"] == 0  # the cap rests on the rim all round
    r = np.hypot(ref[:, 0], ref[:, 1])
    band = np.abs(r - c["r_contact"]) <= np.sqrt(H * R)
    pointwise = np.sqrt(np.mean((m["fields"]["K"][band] / K_CAP - 1.0) ** 2))
    return abs(c["K_rim_band"] / K_CAP - 1.0), abs(c["K_rim"] / K_CAP - 1.0), pointwise


def test_rim_band_converges_at_second_order_on_the_lattice():
    errs = []
    for n in (15, 30, 60):
        lat = lattice.hexagon(n, SIDE / n)
        errs.append(cap_errors(lat.points, lat.triangles, R))
    band, nearest, _ = np.array(errs).T
    assert band[0] < 1e-4
    assert np.all(band[:-1] / band[1:] > 3.0), band  # 4.0 per halving measured
    assert np.all(nearest[:-1] / nearest[1:] > 3.0), nearest  # regular: pointwise converges


def test_rim_band_converges_on_an_irregular_mesh_where_the_vertex_does_not():
    from fem.mesh import sheet_mesh

    errs = []
    for f in (1, 2, 4):
        m = sheet_mesh("disk", 26.0, 17.0, 2.0 / f, 0.7 / f, 0.7 / f)
        errs.append(cap_errors(as3(m.points), m.triangles, 17.0))
    band, nearest, pointwise = np.array(errs).T
    assert np.all(band[:-1] / band[1:] > 2.0), band  # 3.9, 2.8 per halving measured
    assert band[-1] < 1e-3
    # deficit / area of one vertex: O(1) wrong on an irregular mesh at every size
    assert np.all(pointwise > 0.02), pointwise
    assert np.all(nearest > 3.0 * band), (nearest, band)


def test_rim_band_of_the_ideal_cone_vanishes():
    from ideal import ideal_surface

    for n, tol in ((30, 1e-3), (60, 1e-4)):  # 1.0e-4, 1.7e-5 K0 measured
        lat = lattice.hexagon(n, SIDE / n)
        m = dcone_measures(lat.points, ideal_surface(lat.points, EPS, R), lat.triangles, R,
                           EPS, band_width=SIDE / n, thickness=H)
        c = m["curvature"]
        assert m["lifted_regions"] >= 1 and 90.0 < m["aperture_deg"] < 180.0
        assert abs(c["K_rim_band_over_K0"]) < tol, c["K_rim_band_over_K0"]
        assert c["K_rim_band_width"] == pytest.approx(2.0 * np.sqrt(H * R), rel=1e-15)
        # the contacting side of the band only: not the whole annulus
        r = np.hypot(lat.points[:, 0], lat.points[:, 1])
        annulus = int(np.sum(np.abs(r - c["r_contact"]) <= np.sqrt(H * R)))
        assert 0.5 * annulus < c["K_rim_band_vertices"] < 0.75 * annulus


def bumped_cone(reference, R):
    """The ideal d-cone with its tip raised by 0.02 epsilon R inside r < 0.08 R,
    so that the OP fit (beyond 0.1 R, on the contacting cone z = z0 - epsilon
    rho) reads a core radius of 0.02 R."""
    from ideal import ideal_surface

    x = ideal_surface(reference, EPS, R)
    r = np.hypot(reference[:, 0], reference[:, 1])
    r0 = 0.08 * R
    x[:, 2] += np.where(r < r0, 0.02 * EPS * R * (1 - (r / r0) ** 2) ** 2, 0.0)
    return x


@pytest.mark.parametrize("surface", ["cap", "cone"])
def test_dimensionless_fields_do_not_depend_on_the_scale(surface):
    """The R = 20 scene on hexagon(30) scaled by s, h and the bands with it.

    The rules kept in lattice units (24 azimuth bins of at least 1.5 a, the
    3 a window round the rim, the 2 a annulus of the lift-off) pick the same
    vertices at every s only while 2 pi R / 1.5 < 24, so the scene is scaled
    down (R = 1.25, 2.5, 5); powers of two keep the products exact. The cap's
    OP fit is a line through a sphere, which depends on the vertices the 0.5 a
    ray picks: its core radius is left out.
    """
    lat = lattice.hexagon(30)
    x = spherical_cap(lat.points, R, RHO, STANDOFF) if surface == "cap" else \
        bumped_cone(lat.points, R)
    keys = [k for k in DIMENSIONLESS if not (surface == "cap" and k == "core_radius_over_R")]
    got = []
    for s in (1 / 16, 1 / 8, 1 / 4):
        c = dcone_measures(s * lat.points, s * x, lat.triangles, s * R, EPS, band_width=s,
                           thickness=s * H)["curvature"]
        assert c["negative_band_width_over_sqrt_hR"] == pytest.approx(
            c["negative_band_width"] / np.sqrt(s * H * s * R), rel=1e-15, nan_ok=True)
        got.append([c[k] for k in keys] + [c["K_rim_band_vertices"], c["rim_points"]])
    for g in got[1:]:
        np.testing.assert_allclose(g, got[0], rtol=1e-12, atol=1e-15)
    values = dict(zip(keys, got[0], strict=False))
    if surface == "cap":
        assert values["K_rim_band_over_K0"] == pytest.approx(K_CAP / (EPS / (R * np.sqrt(
            1 + EPS**2))) ** 2, rel=1e-3)
    else:
        assert values["core_radius_over_R"] == pytest.approx(0.02, rel=1e-12)
    assert values["r_contact_over_R"] == pytest.approx(1.0, abs=0.05)


def test_band_fields_need_the_thickness_and_leave_the_others_alone():
    lat = lattice.hexagon(30)
    x = spherical_cap(lat.points, R, RHO, STANDOFF)
    without = dcone_measures(lat.points, x, lat.triangles, R, EPS)["curvature"]
    with_h = dcone_measures(lat.points, x, lat.triangles, R, EPS, thickness=H)["curvature"]
    for k in ("K_rim_band", "K_rim_band_over_K0", "K_rim_band_width", "K_rim_band_vertices",
              "negative_band_width_over_sqrt_hR"):
        assert without[k] is None and with_h[k] is not None
    same = [k for k in without if without[k] is not None]
    assert {k: with_h[k] for k in same} == {k: without[k] for k in same}
    assert without["r_contact_over_R"] == without["r_contact"] / R
    assert without["core_radius_over_R"] == without["core_radius"] / R
    gap = lifted_regions(lat.points, x, R)["contact_gap"]
    assert gap == pytest.approx(1.5 * STANDOFF, rel=0.05)  # 1.5 x the smallest gap
    assert without["lift_threshold_over_R"] == gap / R
    with pytest.raises(ValueError, match="thickness"):
        dcone_measures(lat.points, x, lat.triangles, R, EPS, thickness=0.0)


def test_rim_band_is_the_deficit_sum_over_the_area_sum():
    lat = lattice.hexagon(10)
    x = spherical_cap(lat.points, 6.0, 20.0, 0.5)
    d = angle_deficit(lat.points, x, lat.triangles)
    A = vertex_areas(lat.points, lat.triangles)
    r = np.hypot(lat.points[:, 0], lat.points[:, 1])
    side = lat.points[:, 0] < 0.0
    got = rim_band(d, A, r, side, 6.0, 1.5)
    sel = side & (np.abs(r - 6.0) <= 1.5)
    assert got["vertices"] == int(sel.sum()) > 0
    assert got["K"] == pytest.approx(d[sel].sum() / A[sel].sum(), rel=1e-14)
    empty = rim_band(d, A, r, side, float("nan"), 1.5)
    assert empty["vertices"] == 0 and np.isnan(empty["K"])


def bump_and_edge_bend(reference, centre, radius, amplitude, r_bend, bend):
    """A flat sheet with a compact bump w = A (1 - rho^2 / b^2)^3 (rho < b about
    ``centre``) and an axisymmetric bend w = B (r - r_bend)^2 beyond ``r_bend``.

    A compact bump in a flat sheet has int K = 0 exactly (Gauss-Bonnet: the
    slope vanishes on a loop round it), and so have the deficits of any vertex
    set holding every triangle it deforms (the triangles the set's edge cuts are
    rigid): its int |K| is not 0. The bend puts K > 0 next to the free edge only.
    """
    ref = np.asarray(reference, dtype=float)
    rho2 = ((ref[:, :2] - centre) ** 2).sum(axis=1) / radius**2
    r = np.hypot(ref[:, 0], ref[:, 1])
    z = np.where(rho2 < 1, amplitude * (1 - rho2) ** 3, 0.0) + \
        np.where(r > r_bend, bend * (r - r_bend) ** 2, 0.0)
    return np.column_stack([ref[:, :2], z])


def test_interior_sector_band_stops_inside_the_free_edge():
    from compare.measures.dcone import inscribed_radius, interior_sector_band

    for n, a in ((30, 1.0), (60, 0.5)):  # the hexagon of side 30 at two spacings
        lat = lattice.hexagon(n, a)
        assert inscribed_radius(lat.points, lat.triangles) == pytest.approx(
            15 * np.sqrt(3), rel=1e-12)
    # the paper's sheet: 59 s lies past the edge (R_p sqrt(3)/2 = 51.96), so the band
    # stops at 0.9 of it; a sheet large enough keeps the paper's 59 s
    assert interior_sector_band(1.0, 60 * np.sqrt(3) / 2) == (
        (20.0, pytest.approx(0.9 * 60 * np.sqrt(3) / 2, rel=1e-15)), (5 * np.pi / 6,
                                                                     7 * np.pi / 6))
    assert interior_sector_band(2.0, 200.0)[0] == (40.0, 118.0)


def test_locality_inside_the_sheet_leaves_the_edge_layer_out():
    # the paper's sheet (R_p = 60, R = 38): a compact bump inside the sector band
    # (int K = 0 exactly) and K > 0 only beyond r = 48, past the interior band's
    # 0.9 x 51.96 = 46.77 but inside the paper's 59
    from compare.measures.curvature import region_integrals
    from compare.measures.dcone import paper_regions, sector_band_interior

    lat = lattice.hexagon(60)
    centre = np.array([-33.0, 0.0])  # the middle of the sector, theta = pi
    x = bump_and_edge_bend(lat.points, centre, 7.0, 0.3, 48.0, 0.01)
    d = angle_deficit(lat.points, x, lat.triangles)
    inner = sector_band_interior(d, lat.points, lat.triangles, 38.0, 0.0)
    bump = ((lat.points[:, :2] - centre) ** 2).sum(axis=1) < 8.0**2
    assert inner["r_max"] == pytest.approx(0.9 * 30 * np.sqrt(3), rel=1e-12)
    assert inner["int_abs_K"] == pytest.approx(np.abs(d[bump]).sum(), rel=1e-12)
    assert inner["int_abs_K"] > 1e-3
    assert abs(inner["int_K"]) < 1e-13  # Gauss-Bonnet, to round-off
    assert inner["locality"] < 1e-10
    # the paper's band reaches the bend by the edge: its ratio is the edge's
    band = region_integrals(d, lat.points, *paper_regions(1.0)["sector_band"], 0.0)
    assert abs(band["int_K"]) / band["int_abs_K"] > 0.1  # 0.26
    # dcone_measures reports the same band at its own buckled axis
    m = dcone_measures(lat.points, x, lat.triangles, 38.0, EPS)
    c = m["curvature"]
    own = sector_band_interior(d, lat.points, lat.triangles, 38.0,
                               m["buckled_axis_deg"] or 0.0)
    assert c["sector_band_interior"] == {"int_K": own["int_K"], "int_abs_K": own["int_abs_K"]}
    assert c["sector_band_interior_r_max"] == own["r_max"]
    assert c["locality_sector_interior"] == pytest.approx(own["locality"], rel=1e-15,
                                                          nan_ok=True)


def test_interior_sector_band_integrates_a_known_curvature():
    # z = r^2 / (2 rho) over the paper's sheet: int K over the band 20 <= r < 46.77,
    # theta in [5 pi / 6, 7 pi / 6], is the Gauss map's area (pi / 3) (cos psi1 - cos
    # psi2), tan psi = r / rho
    lat = lattice.hexagon(60)
    rho = 80.0
    r = np.hypot(lat.points[:, 0], lat.points[:, 1])
    x = np.column_stack([lat.points[:, :2], r**2 / (2 * rho)])
    from compare.measures.dcone import sector_band_interior

    got = sector_band_interior(angle_deficit(lat.points, x, lat.triangles), lat.points,
                               lat.triangles, 38.0, 17.0)
    r2 = 0.9 * 30 * np.sqrt(3)
    exact = np.pi / 3 * (np.cos(np.arctan(20 / rho)) - np.cos(np.arctan(r2 / rho)))
    assert got["r_max"] == pytest.approx(r2, rel=1e-12)
    assert got["int_K"] == pytest.approx(exact, rel=1e-2)  # the selection's staircase: 0.36 %
    assert got["int_abs_K"] == pytest.approx(got["int_K"], rel=1e-12)  # K > 0 throughout
    assert got["locality"] == pytest.approx(1.0, rel=1e-12)
