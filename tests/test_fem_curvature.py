"""Continuum region integrals of K = det grad grad w: the slope map's boundary form
(compare.measures.curvature.gauss_map_area, region_loops) and the FEM's recovered slope
(fem.curvature), against closed forms."""

import numpy as np
import pytest

from compare.measures import continuum_region_integrals
from compare.measures.curvature import continuum_region_integral, gauss_map_area, region_loops
from fem.curvature import slope_map_curvature
from fem.mesh import sheet_mesh
from fem.plate import FvKPlate, PlateModel
from fem.points import point_values

HEX = 10.0 * np.column_stack([np.cos(np.radians(np.arange(6) * 60.0)),
                              np.sin(np.radians(np.arange(6) * 60.0))])


def identity(p):
    # the slope of w = |x|^2 / 2: K = 1, so int K = the region's area
    return np.asarray(p, dtype=float)


@pytest.mark.parametrize(("r_range", "theta", "area"), [
    ((0.0, 5.0), None, np.pi * 25),
    ((2.0, 5.0), None, np.pi * 21),
    ((2.0, 5.0), (0.3, 1.2), 0.9 * 21 / 2),
    ((0.0, 5.0), (-0.4, 0.4), 0.8 * 25 / 2),
    # beyond the inscribed radius 5 sqrt 3: the hexagon of side 10 minus the disk
    ((6.0, np.inf), None, 1.5 * np.sqrt(3) * 100 - np.pi * 36),
])
def test_boundary_form_gives_region_areas(r_range, theta, area):
    loops = region_loops(r_range, theta, 17.0, HEX, spacing=0.01)
    got = continuum_region_integral(identity, [loops])[0]
    assert got == pytest.approx(area, rel=2e-5)


def test_interior_sector_band_of_the_boundary_form():
    # K = 1: the band inside the sheet is the annular sector 20 s <= r < 0.9 x the
    # hexagon's inscribed radius 5 sqrt 3 (59 s lies past the edge), pi / 3 wide
    R = 10.0
    out = continuum_region_integrals(identity, R, 17.0, HEX, spacing=0.01)
    r1, r2 = 20 * R / 38, 0.9 * 5 * np.sqrt(3)
    assert out["sector_band_interior"]["int_K"] == pytest.approx(np.pi / 6 * (r2**2 - r1**2),
                                                                 rel=2e-5)
    assert out["sector_band_interior"]["int_abs_K"] is None  # no per-triangle |K| given


def test_clipped_sector_and_orientation():
    # a sector reaching past the outline is clipped to it: the union of the four
    # quarter sectors is the whole hexagon, whatever the axis
    quarters = [region_loops((0.0, np.inf), (q * np.pi / 2, (q + 1) * np.pi / 2), 7.0, HEX)
                for q in range(4)]
    total = continuum_region_integral(identity, quarters).sum()
    assert total == pytest.approx(1.5 * np.sqrt(3) * 100, rel=1e-9)
    # a tilted plane has no Gaussian curvature; reversing a loop flips the sign
    loop = region_loops((0.0, 4.0), None, 0.0, None)[0]
    assert gauss_map_area(np.tile([0.3, -0.1], (len(loop), 1))) == 0.0
    assert gauss_map_area(loop[::-1]) == pytest.approx(-gauss_map_area(loop))


def _plate(size, half=False, radius=10.0):
    mesh = sheet_mesh("disk", radius, None, size, core_size=size, half=half)
    model = PlateModel(young_2d=1.0, poisson=1 / 3, bending=1e-3)
    return FvKPlate(mesh, model)


def _project_w(plate, w):
    bw = plate.basis.split_bases()[1]
    x = np.zeros(plate.N)
    x[plate.basis.split_indices()[1]] = bw.project(w)
    return x


def _outline(plate, mirror):
    from scipy.spatial import ConvexHull

    p = plate.mesh.points
    if mirror:
        p = np.vstack([p, p * [1, -1]])
    return p, p[ConvexHull(p).vertices]


@pytest.mark.parametrize("mirror", [False, True])
def test_quadratic_fields_are_exact(mirror):
    # Morley holds quadratics exactly, so the recovered slope is exact: a sphere
    # cap gives K = 1 / rho^2 times the area, a saddle minus that, on full and
    # mirrored sheets
    plate = _plate(2.0, half=mirror)
    rho = 25.0
    for sign in (1.0, -1.0):
        x = _project_w(plate, lambda p, s=sign: (p[0] ** 2 + s * p[1] ** 2) / (2 * rho)
                       + 0.02 * p[0])
        c = slope_map_curvature(plate, x)
        pts, outline = _outline(plate, mirror)
        tri = plate.mesh.triangles
        if mirror:
            tri = np.vstack([tri, tri + len(plate.mesh.points)])
        out = continuum_region_integrals(c["slope"], 38.0 / 3.8, 0.0, outline, spacing=0.01)
        s = 1 / 3.8  # regions scale with R / 38
        assert out["core"]["int_K"] == pytest.approx(sign * np.pi * (20 * s) ** 2 / rho**2,
                                                     rel=2e-6)
        # r = 50 s lies beyond the disk: the rim region is clipped to the outline
        sheet = gauss_map_area(outline)
        assert out["rim_region"]["int_K"] == pytest.approx(
            sign * (sheet - np.pi * (20 * s) ** 2) / rho**2, rel=2e-6)
        if not mirror:
            # the per-triangle integrals partition the sheet's total
            assert c["int_K"].sum() * rho**2 == pytest.approx(
                sign * sheet, rel=1e-6)


def test_axisymmetric_bump_converges_at_second_order():
    # w = A exp(-r^2 / 2 s^2): int_{r<c} K dA = pi w_r(c)^2 (axisymmetric), from
    # the slope on the circle alone; the recovered slope's error falls as h^2
    A, s0, c = 2.0, 3.0, 3.0
    exact = np.pi * (A * c / s0**2 * np.exp(-(c**2) / (2 * s0**2))) ** 2
    errors = []
    for size in (1.0, 0.5, 0.25):
        plate = _plate(size, radius=6.0)
        x = _project_w(plate, lambda p: A * np.exp(-(p[0] ** 2 + p[1] ** 2) / (2 * s0**2)))
        slope = slope_map_curvature(plate, x)["slope"]
        got = continuum_region_integral(slope, [region_loops((0.0, c), None, 0.0, None,
                                                             spacing=0.02)])[0]
        errors.append(abs(got / exact - 1))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    # measured: errors 4.7e-3, 1.4e-3, 3.9e-4, orders 1.70, 1.91 (asymptotic 2)
    assert errors[-1] < 1e-3
    assert orders.min() > 1.5 and orders[-1] > 1.8, (errors, orders)


def test_point_values_outside_the_mesh_is_an_error():
    plate = _plate(2.0)
    gb = plate.basis.split_bases()[1]
    with pytest.raises(ValueError, match=r"point \(11, 0\) is outside the mesh"):
        point_values(gb, np.array([[11.0], [0.0]]))
