"""Adaptive refinement of the plate (fem/adapt.py, fem.dcone._adapt)."""

import numpy as np
import pytest

from fem.adapt import (
    SizeRule,
    error_indicator,
    level_errors,
    next_sizes,
    sequence_errors,
    triangle_sizes,
    vertex_sizes,
)


def _plate(mesh_size):
    from fem.mesh import sheet_mesh
    from fem.plate import FvKPlate, PlateModel

    mesh = sheet_mesh("disk", 1.0, None, mesh_size, mesh_size, mesh_size)
    return FvKPlate(mesh, PlateModel(young_2d=100.0, poisson=0.3, bending=1.0,
                                     element="p3-argyris"))


def _state(plate, w_of, u_of):
    from fem.assembly import l2_project

    bu, bw = plate.basis.split_bases()
    iu, iw = plate.basis.split_indices()
    x = np.zeros(plate.N)
    x[iu] = l2_project(bu, u_of)
    x[iw] = l2_project(bw, w_of)
    return x


def test_indicator_vanishes_on_fields_the_recovery_represents():
    # w quadratic (constant curvature) and u linear: kappa_h and eps_h are
    # polynomials of degree <= 2, continuous, so their P3 recovery is exact and
    # eta is round-off (relative to the fields' own energy-norm size)
    plate = _plate(0.3)
    x = _state(plate, lambda p: 0.3 * p[0] ** 2 - 0.2 * p[0] * p[1] + 0.1 * p[1] ** 2,
               lambda p: np.array([0.01 * p[0] + 0.02 * p[1], -0.03 * p[0]]))
    eta = error_indicator(plate, x)
    assert eta["total"] < 1e-9
    assert eta["eta"].shape == (plate.skmesh.t.shape[1],)


def test_indicator_converges_at_the_recovery_order():
    # a smooth non-polynomial w: kappa_h of the Argyris projection is O(h^4) from
    # the exact curvature and the P3 recovery too, so eta_total falls as h^4;
    # measured between meshes 0.2, 0.1, 0.05 the observed order lies within 0.5
    # of it (the coarsest mesh is not yet asymptotic)
    def w(p):
        return np.sin(2 * p[0]) * np.cos(1.5 * p[1])

    def u(p):
        return np.zeros_like(p)

    totals, sizes = [], []
    for hs in (0.2, 0.1, 0.05):
        plate = _plate(hs)
        totals.append(error_indicator(plate, _state(plate, w, u))["bend"].sum() ** 0.5)
        sizes.append(np.sqrt(np.pi / plate.skmesh.t.shape[1]))  # mean element size
    order = np.log(totals[1] / totals[2]) / np.log(sizes[1] / sizes[2])
    assert order == pytest.approx(4.0, abs=0.5)


def test_equal_indicators_shrink_by_the_rule_and_stay_in_bounds():
    rule = SizeRule(order=2.0, reduction=2.0, min_size=0.1, max_size=1.0)
    h = np.full(16, 0.8)
    # equal shares: eta_bar = eta / reduction, so h -> h reduction^(-1/p)
    np.testing.assert_allclose(next_sizes(h, np.full(16, 3.0), rule), 0.8 / np.sqrt(2.0))
    eta = np.array([1e6] + [1e-6] * 15)
    # order 1: the big one asks for 1 / (2 sqrt 16) of its size, the rest for more
    out = next_sizes(h, eta, SizeRule(order=1.0, reduction=2.0, min_size=0.1, max_size=1.0))
    assert out[0] == pytest.approx(0.8 * rule.shrink)  # at most 1/3 per level
    np.testing.assert_allclose(out[1:], 1.0)  # grown by at most 2, capped at max_size


def test_vertex_sizes_are_graded():
    from dcone.topology import edges_from_triangles
    from fem.mesh import sheet_mesh

    m = sheet_mesh("disk", 10.0, None, 1.0, 1.0, 1.0)
    h = np.where(np.hypot(*m.points[m.triangles].mean(axis=1).T) < 2.0, 0.05, 1.0)
    s = vertex_sizes(m.points, m.triangles, h, grading=0.3)
    e = edges_from_triangles(m.triangles)
    d = np.linalg.norm(m.points[e[:, 0]] - m.points[e[:, 1]], axis=1)
    assert np.all(np.abs(s[e[:, 0]] - s[e[:, 1]]) <= 0.3 * d * (1 + 1e-12))
    assert s.min() == pytest.approx(0.05)


def test_triangle_size_of_an_equilateral_triangle_is_its_side():
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, np.sqrt(3.0)]])
    assert triangle_sizes(pts, np.array([[0, 1, 2]]))[0] == pytest.approx(2.0)


def test_level_errors_extrapolate_a_geometric_sequence_exactly():
    q = [1 + 0.5 ** k for k in range(4)]
    e = level_errors(q, 1.0)
    assert e["method"] == "richardson"
    assert e["limit"] == pytest.approx(1.0, abs=1e-15)
    assert e["error"] == pytest.approx(0.125)
    assert e["ratio"] == pytest.approx(0.5)
    # non-monotone: the last change itself
    e = level_errors([1.0, 1.2, 1.1], 2.0)
    assert e["method"] == "last change" and e["error"] == pytest.approx(0.05)
    # growing changes of one sign: not converging, the change over two levels
    e = level_errors([1.0, 1.1, 1.3], 1.0)
    assert e["method"] == "growing changes" and e["error"] == pytest.approx(0.3)
    assert e["ratio"] == pytest.approx(2.0)
    assert sequence_errors([{"quantities": {"a": [1.0, 1.0]}}]) == {}


@pytest.fixture(scope="module")
def paper_adaptive():
    from compare.scene.config import load_scene
    from compare.scene.run import run_scene

    scene = load_scene(preset="paper", model="fem", overrides=["fem.symmetry=mirror"])
    return run_scene(scene)


QUANTITIES = {"energy", "push_force", "sector_band_int_K", "sector_band_int_abs_K", "core_int_K",
              "core_int_abs_K", "rim_region_int_K", "rim_region_int_abs_K"}


def test_adaptive_paper_dcone_meets_its_tolerance(paper_adaptive):
    result, _ = paper_adaptive
    assert result["converged"], result["message"]
    ad = result["adaptivity"]
    assert ad["met"] and len(ad["levels"]) >= 3
    assert set(ad["errors"]) == QUANTITIES
    assert all(e["error"] <= 0.02 for e in ad["errors"].values())
    assert ad["summary"].startswith("fem.tolerance = 0.02 met after")
    dofs = [lv["dofs"] for lv in ad["levels"]]
    assert dofs == sorted(dofs)
    assert result["parameters"]["refinement"] == "adaptive"
    assert result["parameters"]["mesh_size"] == 6.0
    assert result["lifted_regions"] == 1
    # within the tolerance of the reference: the same ladder continued to
    # 273,695 dofs (benchmarks/bench_adaptive.py --symmetry mirror, stored in
    # benchmarks/data/adaptive_mirror.json; docs/benchmarks.md), whose own
    # last changes are <= 1.2 % of each scale
    for name, ref in REFERENCE.items():
        value, scale = ad["levels"][-1]["quantities"][name]
        assert abs(value - ref) / scale <= 0.02, name


# the finest level of the mirror paper reference
# (benchmarks/data/adaptive_mirror.json)
REFERENCE = dict(energy=1.836517e-3, push_force=1.155262e-3, sector_band_int_K=-7.168658e-4,
                 sector_band_int_abs_K=2.418856e-3, core_int_K=-1.992463e-4,
                 core_int_abs_K=0.1138945, rim_region_int_K=-2.737907e-3,
                 rim_region_int_abs_K=3.021238e-2)


def test_adaptive_mesh_puts_its_elements_where_the_sheet_bends(paper_adaptive):
    # on the final mesh (fold on the mirror line, take-off at +-37.5 deg):
    # measured median sizes 0.77 a in the fold at r = 15-25 a against 4.3 a on
    # the cone resting on the rim there, 0.64 a at the take-off on the rim
    # against 1.7 a where it rests, 0.012 a at the punch; asserted with a
    # margin of ~1.5x
    result, surface = paper_adaptive
    ref, tri = surface["reference"], surface["triangles"]
    h = triangle_sizes(ref[:, :2], tri)
    c = ref[tri][:, :, :2].mean(axis=1)
    r, th = np.hypot(*c.T), np.degrees(np.abs(np.arctan2(c[:, 1], c[:, 0])))
    takeoff = min(abs((t + 180) % 360 - 180) for t in result["takeoff_deg"])
    mid, rim = (r > 15) & (r < 25), (r > 37) & (r < 39)
    resting = th > 120
    assert np.median(h[mid & (th < 10)]) < 0.25 * np.median(h[mid & resting])
    assert np.median(h[rim & (np.abs(th - takeoff) < 10)]) < 0.5 * np.median(h[rim & resting])
    assert np.median(h[r < 0.3]) < 0.01 * np.median(h[mid & resting])


def test_a_spent_level_budget_is_reported():
    from compare.scene.config import load_scene
    from compare.scene.run import run_scene

    scene = load_scene(preset="small", model="fem", overrides=[
        "fem.symmetry=mirror", "fem.max_levels=1", "fem.tolerance=0.001"])
    result, _ = run_scene(scene)
    ad = result["adaptivity"]
    assert result["converged"] and not ad["met"]
    assert len(ad["levels"]) == 2
    assert ad["summary"].startswith("fem.tolerance = 0.001 NOT met after 1 adaptive level(s); "
                                    "largest estimated error")


def test_a_failed_level_leaves_the_last_converged_one(monkeypatch):
    # the second solve (adaptive level 1) made to fail: the result is level 0's
    # converged state, and the summary says which level failed and why
    import fem.dcone as fd
    from compare.scene.config import load_scene
    from compare.scene.run import run_scene

    real, calls = fd._best_of_starts, []

    def flaky(*args, **kwargs):
        best, nit, chords, starts = real(*args, **kwargs)
        calls.append(best)
        if len(calls) == 2:
            best.success, best.message = False, "iteration limit reached (test)"
        return best, nit, chords, starts

    monkeypatch.setattr(fd, "_best_of_starts", flaky)
    scene = load_scene(preset="small", model="fem", overrides=[
        "fem.symmetry=mirror", "fem.max_levels=1"])
    result, _ = run_scene(scene)
    ad = result["adaptivity"]
    assert result["converged"] and not ad["met"]
    assert ad["failed_level"]["level"] == 1
    assert ad["failed_level"]["message"] == "iteration limit reached (test)"
    assert [lv["level"] for lv in ad["levels"]] == [0]
    assert result["counts"]["dofs"] == ad["levels"][0]["dofs"]
    assert ad["summary"].endswith("did not converge (iteration limit reached (test)): the "
                                  "result is level 0's")


def test_the_rim_cap_comes_down_to_the_boundary_layer_by_a_third_a_level():
    from compare.scene.config import load_scene
    from fem.dcone import _rim_cap, _size_rule, rim_size

    def cap_of(sets, rim_now):
        p = load_scene(preset="paper", model="fem", overrides=sets).params()
        rule = _size_rule(p, p.mesh.mesh_size)
        return _rim_cap(p, rule, rim_now), rim_size(p, rule.max_size), rule

    thin = ["sheet.thickness=0.0038"]  # sqrt(h R) = 0.3800 a against a first rim of 2 a
    layer = np.sqrt(0.0038 * 38.0)
    cap, first, rule = cap_of(thin, 2.0)
    assert first == 2.0 and rule.shrink == pytest.approx(1 / 3)
    assert cap == pytest.approx(2.0 / 3)  # a third of the rim elements now
    assert cap_of(thin, 2.0 / 3)[0] == pytest.approx(layer)  # 2/9 is below the layer
    assert cap_of(thin, layer)[0] == pytest.approx(layer)  # and it stays there
    # the paper's sheet: the layer (1.969 a) is about the first rim size itself
    assert cap_of([], 2.0)[0] == pytest.approx(np.sqrt(0.102 * 38.0))
    # a rim size the user set is kept on every level
    assert cap_of(thin + ["fem.rim_size=1.5"], 1.5)[0] == pytest.approx(1.5)


def test_transfer_between_two_polygons_of_a_disk_is_exact_on_quadratics():
    # two meshes of one disk: the finer one's edge vertices and quadrature points
    # bulge past the coarser one's polygon (by up to its sagitta), where the
    # coarse triangle's polynomial is continued (fem.points.TRANSFER_REACH).
    # Quadratic u and w lie in both spaces, so the carried state is exact
    from fem.assembly import l2_project
    from fem.mesh import sheet_mesh
    from fem.plate import FvKPlate, PlateModel
    from fem.points import PlateField, transfer

    def w_of(q):
        return 0.3 + 0.2 * q[0] - 0.1 * q[1] + 0.05 * q[0] * q[1] - 0.07 * q[1] ** 2

    def u_of(q):
        return np.array([0.01 * q[0] ** 2 - 0.02 * q[1], 0.03 * q[0] * q[1]])

    model = PlateModel(young_2d=3.0, poisson=0.3, bending=0.01, element="p3-argyris")
    coarse = FvKPlate(sheet_mesh("disk", 1.0, None, 0.4, core_size=0.2), model)
    fine = FvKPlate(sheet_mesh("disk", 1.0, None, 0.17, core_size=0.1), model)
    x = np.zeros(coarse.N)
    bu, bw = coarse.basis.split_bases()
    iu, iw = coarse.basis.split_indices()
    x[iu], x[iw] = l2_project(bu, u_of), l2_project(bw, w_of)
    moved = transfer(PlateField.of(coarse, x), None, fine)
    p = fine.mesh.points.T
    assert np.abs(fine.deflection_at_vertices(moved) - w_of(p)).max() < 1e-10
    assert np.abs(fine.displacement_at_vertices(moved) - u_of(p).T).max() < 1e-10
    # a point well outside the sheet is still refused
    with pytest.raises(ValueError, match="is outside the mesh"):
        PlateField.of(coarse, x).w(np.array([[1.3], [0.0]]))
