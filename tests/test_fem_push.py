"""The FEM's centre push: a point, a rigid flat punch of radius rho (deflection
mode), or a pressure pad of radius rho (force mode)."""

import numpy as np
import pytest

from compare.scene.config import ConfigError, load_scene
from fem.mesh import sheet_mesh
from fem.plate import FvKPlate, PlateModel, solve_plate


def _small_dcone(push_radius, mesh_size=3.0, core=0.1, previous=None):
    """The small scene on a mirror half sheet, solved from the developable start or
    from ``previous`` (a coarser ``(plate, result)``, carried over: one branch)."""
    from fem.dcone import developable_start, plate_material
    from fem.points import transfer

    scene = load_scene(preset="small", model="fem", overrides=["fem.symmetry=mirror"])
    R = scene.rim.radius
    mat = plate_material(scene.params())
    mesh = sheet_mesh("hexagon", 20.0, R, mesh_size, mesh_size / 3, core, half=True,
                      push_radius=push_radius)
    model = PlateModel(**mat, deflection=0.15 * R, rim_radius=R,
                       rim_stiffness=1e4 * mat["bending"] / (mesh_size / 3) ** 3)
    plate = FvKPlate(mesh, model)
    x0 = developable_start(plate, scene.params(), 0.0) if previous is None else \
        transfer(previous[0], previous[1].x, plate)
    x0 = plate.relax_membrane(plate.hold_push(x0))
    return plate, solve_plate(mesh, model, x0=x0, eig_check=True, plate=plate)


@pytest.fixture(scope="module")
def punched():
    return _small_dcone(0.5)


def test_punch_is_rigid_flat_and_its_edge_is_exact(punched):
    plate, res = punched
    assert res.success, res.message
    mesh = plate.mesh
    r = np.hypot(*mesh.points.T)
    inside = mesh.push_vertices()
    assert np.all(r[inside] <= 0.5 * (1 + 1e-9))
    # the circle is embedded: a ring of vertices on r = rho, none just outside it
    assert np.sum(np.abs(r - 0.5) < 1e-9) >= 8
    assert np.all(np.abs(r[np.setdiff1d(np.arange(len(r)), inside)] - 0.5) > 1e-3)
    np.testing.assert_array_equal(res.x[plate.push_w], 0.15 * 13.0)
    np.testing.assert_array_equal(res.x[plate.push_slopes], 0.0)
    assert len(plate.push_slopes) > len(plate.push_w)  # the disk's edges, all held
    assert res.centre_deflection == 0.15 * 13.0


def test_the_rim_carries_the_punch_force(punched):
    # vertical force balance: the internal energy is invariant under a rigid lift
    # (all Morley vertex values + c), so at equilibrium the push's reaction is the
    # rim's contact force, summed over the same translation
    plate, res = punched
    f = plate._f["rim_residual"].assemble(plate.rim_basis,
                                          prev=plate.rim_basis.interpolate(res.x))
    rim_force = float(f[plate.w_nodal].sum())
    assert res.reaction > 0
    assert res.reaction == pytest.approx(rim_force, rel=1e-6)


def test_pad_is_the_force_and_matches_the_closed_form():
    # clamped circular plate, linear limit, uniform load of resultant F on r <= b:
    # w0 = F / (16 pi D) (R^2 - 3 b^2 / 4 + b^2 ln(b / R)) (Maxwell reciprocity on
    # the point-load Green's function, integrated over the pad); the point load's
    # R^2 / (16 pi D) is 9.4 % larger at b = 0.2 R
    R, D, b = 1.0, 1.0, 0.2
    closed = (R**2 - 0.75 * b**2 + b**2 * np.log(b / R)) / (16 * np.pi * D)
    errors = []
    for hs in (0.1, 0.05):
        mesh = sheet_mesh("disk", R, None, hs, core_size=0.4 * hs, push_radius=b)
        model = PlateModel(young_2d=1e-6, poisson=0.3, bending=D, edge_bending="clamped",
                           edge_inplane="immovable", force=1.0)
        res = solve_plate(mesh, model)
        assert res.success, res.message
        plate = res.plate
        one = np.zeros(plate.N)
        one[plate.w_nodal] = 1.0  # w = 1 everywhere in the Morley space
        assert plate._push_load @ one == pytest.approx(1.0, rel=1e-12)
        assert res.energy["push"] == pytest.approx(-float(plate._push_load @ res.x), rel=1e-12)
        errors.append(abs(res.centre_deflection / closed - 1))
    # measured 2.2 % and 0.56 % (0.14 % at 0.025): second order
    assert errors[-1] < 0.01
    assert np.log2(errors[0] / errors[1]) > 1.7

def test_push_radius_auto_and_bad_values():
    assert load_scene(preset="paper", model="fem").push_radius() == 0.102
    plate = load_scene(model="fem", overrides=[
        "rim.enabled=false", "sheet.shape=disk", "push.force=1.0", "edge.bending=clamped"])
    assert plate.push_radius() == 0.0
    with pytest.raises(ConfigError, match=r"push.radius = -0.1 must be 'auto' or a number >= 0"):
        load_scene(preset="paper", model="fem", overrides=["push.radius=-0.1"])
    with pytest.raises(ConfigError, match=r"push.radius = 10.0 must be below a quarter of "
                                          r"the rim radius \(9.5\)"):
        load_scene(preset="paper", model="fem", overrides=["push.radius=10.0"])


@pytest.mark.slow
def test_punch_energy_converges_where_the_point_push_does_not():
    # the small scene on one branch (each mesh started from the previous one), bulk
    # mesh 2, the element size at the punch (radius h = 0.1 a, the default) halved
    # twice. Measured (Morley): 3.228 / 3.238 / 3.215e-3 k a^2 for core sizes
    # rho / 5, rho / 10, rho / 20. With a held point instead the bending energy in
    # the first ring of elements round the pushed vertex grows without bound
    # (r < 0.1 a: 2.5, 4.7, 8.9, 15.2e-4 for core 0.1 ... 0.0125 a; total
    # 3.67 -> 4.91e-3, above the punch's energy, which bounds the continuum
    # point-push minimum from above: a Morley artefact, docs/models.md)
    rho = 0.1
    state = _small_dcone(rho, mesh_size=3.0, core=rho / 5)
    energies = []
    for core in (rho / 5, rho / 10, rho / 20):
        state = _small_dcone(rho, mesh_size=2.0, core=core, previous=state)
        assert state[1].success, state[1].message
        energies.append(state[1].energy["stretch"] + state[1].energy["bend"])
    assert max(energies) < min(energies) * 1.01
    # the point push on the same ladder, the core halved three times: the energy
    # rises at every step (measured 3.67, 3.84, 4.25, 4.91e-3 k a^2)
    state = _small_dcone(0.0, mesh_size=3.0, core=1.0)
    point = []
    for core in (0.1, 0.05, 0.025, 0.0125):
        state = _small_dcone(0.0, mesh_size=2.0, core=core, previous=state)
        assert state[1].success, state[1].message
        point.append(state[1].energy["stretch"] + state[1].energy["bend"])
    assert np.all(np.diff(point) > 0) and point[-1] > 1.2 * point[0], point


def test_core_grading_sizes_grow_linearly_from_the_push():
    # fem.core_grading: element size = core + alpha * distance from the push circle
    mesh = sheet_mesh("disk", 10.0, None, 2.0, core_size=0.05, push_radius=0.1,
                      core_grading=0.1)
    p, t = mesh.points, mesh.triangles
    edges = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    length = np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1)
    mid = np.hypot(*(0.5 * (p[edges[:, 0]] + p[edges[:, 1]])).T)
    for r in (1.0, 3.0, 6.0):
        near = np.abs(mid - r) < 0.1 * r
        expected = 0.05 + 0.1 * (r - 0.1)
        assert np.median(length[near]) == pytest.approx(expected, rel=0.35)
    coarse = sheet_mesh("disk", 10.0, None, 2.0, core_size=0.05, push_radius=0.1)
    assert len(t) > 2 * len(coarse.triangles)
    with pytest.raises(ValueError, match=r"fem.core_grading must be positive, got 0.0"):
        sheet_mesh("disk", 10.0, None, 2.0, core_grading=0.0)


def test_fields_are_evaluated_alike_in_blocks(monkeypatch):
    # field_at evaluates POINT_BLOCK points at a time (the transfer's peak memory):
    # the values do not depend on the blocks, point for point
    import fem.points as fp
    from fem.mesh import sheet_mesh
    from fem.plate import FvKPlate, PlateModel

    plate = FvKPlate(sheet_mesh("disk", 5.0, None, 1.0),
                     PlateModel(young_2d=1.0, poisson=0.3, bending=1e-3))
    bw = plate.basis.split_bases()[1]
    dofs = bw.project(lambda p: np.sin(p[0]) * np.cos(0.5 * p[1]))
    pts = np.random.default_rng(0).uniform(-3, 3, (2, 50))
    whole = fp.field_at(bw, dofs)(pts)
    monkeypatch.setattr(fp, "POINT_BLOCK", 7)
    assert np.array_equal(fp.field_at(bw, dofs)(pts), whole)
    assert whole.shape == (1, 50)
    # the field itself, to the Morley projection's error at 1 a elements (O(h^2) of
    # the field's curvature: measured 4e-3)
    assert np.allclose(whole[0], np.sin(pts[0]) * np.cos(0.5 * pts[1]), atol=1e-2)
