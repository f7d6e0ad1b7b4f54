"""FvK plate (P2 + Morley) verification: linear limit against closed forms with the
observed order, the in-plane patch test, and the rim penalty."""

from pathlib import Path

import numpy as np
import pytest

from fem.mesh import sheet_mesh
from fem.plate import PlateModel, default_gtol, solve_plate

R, D, NU = 1.0, 1.0, 0.3
CLOSED = {
    # centre deflection of a circular plate (Timoshenko & Woinowsky-Krieger)
    ("force", "clamped"): R**2 / (16 * np.pi * D),
    ("force", "simply_supported"): R**2 * (3 + NU) / (16 * np.pi * D * (1 + NU)),
    ("pressure", "clamped"): R**4 / (64 * D),
    ("pressure", "simply_supported"): R**4 * (5 + NU) / (64 * D * (1 + NU)),
}


@pytest.fixture(scope="module")
def meshes():
    return {h: sheet_mesh("disk", R, None, h, core_size=h / 4) for h in (0.2, 0.1, 0.05)}


@pytest.mark.parametrize(("load", "edge"), list(CLOSED))
def test_linear_plate_converges_to_the_closed_form(meshes, load, edge):
    errors = []
    for mesh in meshes.values():
        model = PlateModel(young_2d=1e-6, poisson=NU, bending=D, edge_bending=edge,
                           edge_inplane="immovable",
                           force=1.0 if load == "force" else None,
                           pressure=1.0 if load == "pressure" else 0.0)
        res = solve_plate(mesh, model)
        assert res.success, res.message
        errors.append(abs(res.centre_deflection / CLOSED[(load, edge)] - 1))
    assert errors[-1] < 0.01  # <= 1 % on the finest test mesh (measured 0.2-0.9 %)
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.7), orders  # observed ~1.9-2.0 (mesh size halves)


def test_patch_test_uniform_stretch_is_exact():
    mesh = sheet_mesh("disk", R, None, 0.3)
    model = PlateModel(young_2d=2.0, poisson=NU, bending=D, edge_bending="clamped",
                       edge_inplane="immovable")
    from fem.plate import FvKPlate

    plate = FvKPlate(mesh, model)
    # u = e x (an affine field, exactly in the space): an equilibrium for the
    # immovable edge holding it, so the residual vanishes on every free dof
    e = 1e-3
    x = np.zeros(plate.N)
    x[plate.basis.split_indices()[0]] = plate.basis.split_bases()[0].project(
        lambda p: np.array([e * p[0], 0 * p[1]]))
    free = plate.free
    fun = plate.objective(x)
    _, g = fun(x[free], 1)
    # the affine field is an equilibrium: zero residual on every free dof
    assert np.abs(g).max() < 1e-12
    energy = plate.energy_terms(x)["stretch"]
    p = mesh.points[mesh.triangles]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = 0.5 * np.sum(np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]))
    c = 2.0 / (1 - NU**2)
    assert energy == pytest.approx(0.5 * c * e**2 * area, rel=1e-12)


def test_rim_penalty_is_unilateral():
    mesh = sheet_mesh("disk", R, 0.6, 0.1)
    base = dict(young_2d=1e-6, poisson=NU, bending=D, edge_bending="free",
                edge_inplane="immovable", rim_radius=0.6, rim_stiffness=1e6)
    # pushed up at the centre against a rim above: the rim holds the sheet down
    up = solve_plate(mesh, PlateModel(**base, deflection=0.01))
    w_rim = up.x[up.plate.w_nodal[np.unique(mesh.rim_edges)]]
    assert up.success and w_rim.max() < 1e-6 and up.reaction > 0
    # pushed down: the sheet leaves the rim and tilts freely about its held
    # centre (zero modes: the shift search starts at ROTATION_SHIFT; unshifted,
    # double precision took 33 Newton steps here, 1 from it, measured). No rim
    # force, no energy -- up to
    # round-off: a rigid tilt about a rim point is free, and a rim node left at
    # w ~ 4e-16 (measured) costs 1e6 x (4e-16)^2 ~ 1e-25 (measured 6e-28) -- and
    # no push force, to the solve's tolerance: the free sheet balances the push
    # by its residual forces, each within gtol (measured: 2.8e-9 with float32
    # factors, 3 Newton steps to gtol = 2.8e-9; 3.0e-9 in double, 1 step)
    down = solve_plate(mesh, PlateModel(**base, deflection=-0.01))
    assert down.energy["rim"] < 1e-20
    assert abs(down.reaction) < 2 * default_gtol(down.plate, down.plate.initial())


@pytest.mark.parametrize("element,edge", [("p3-morley", "free"), ("p3-argyris", "free"),
                                          ("p3-morley", "clamped"), ("p2-morley", "free"),
                                          ("p4-argyris", "free")])
def test_vectorised_assembly_equals_the_scikit_fem_forms(element, edge):
    # clamped: fixed w dofs and an immovable edge (fixed u dofs) through the
    # compiled scatter's skipped slots
    from fem.plate import FvKPlate

    mesh = sheet_mesh("disk", R, 0.6, 0.15)
    model = PlateModel(young_2d=3.0, poisson=NU, bending=0.01, gaussian=-0.02,
                       edge_bending=edge, edge_inplane="free" if edge == "free" else "immovable",
                       pressure=0.7, element=element)
    plate = FvKPlate(mesh, model)
    x = 0.05 * np.random.default_rng(0).standard_normal(plate.N)
    (es, eb), g, K = plate.reference_forms(x)
    s, b, _ = plate.fast.energy(x)
    assert s == pytest.approx(es, rel=1e-12) and b == pytest.approx(eb, rel=1e-12)
    assert np.abs(plate.fast.gradient(x) - g).max() <= 1e-13 * np.abs(g).max()
    Kf = K[plate.free][:, plate.free]
    assert abs(plate.fast.hessian(x) - Kf).max() <= 1e-13 * abs(Kf).max()
    # and the gradient is the derivative of the energy
    d = np.random.default_rng(1).standard_normal(plate.N)
    t = 1e-6

    def energy(y):
        return sum(plate.fast.energy(y))

    fd = (energy(x + t * d) - energy(x - t * d)) / (2 * t)
    assert fd == pytest.approx(plate.fast.gradient(x) @ d, rel=1e-7)


@pytest.mark.parametrize("element", ["p3-morley", "p3-argyris"])
def test_tabulated_rim_contact_equals_the_scikit_fem_forms(element):
    # fem.assembly.RimContact (B x at the rim's quadrature points) against the
    # generic forms it replaced, on a state with the rim partly in contact
    from fem.plate import FvKPlate

    mesh = sheet_mesh("disk", R, 0.6, 0.15)
    model = PlateModel(young_2d=3.0, poisson=NU, bending=0.01, edge_bending="free",
                       edge_inplane="free", rim_radius=0.6, rim_height=0.01,
                       rim_stiffness=50.0, element=element)
    plate = FvKPlate(mesh, model)
    x = 0.02 * np.random.default_rng(2).standard_normal(plate.N)
    rim = plate.rim
    gap = rim.gap(x)
    assert 0 < np.count_nonzero(gap) < gap.size  # some in contact, some not
    f, ip = plate._f, plate.rim_basis.interpolate(x)
    e = f["rim_energy"].assemble(plate.rim_basis, prev=ip)
    g = f["rim_residual"].assemble(plate.rim_basis, prev=ip)
    K = f["rim_tangent"].assemble(plate.rim_basis, prev=ip).tocsr()[plate.free][:, plate.free]
    assert rim.energy(x) == pytest.approx(e, rel=1e-12)
    assert np.abs(rim.gradient(x) - g).max() <= 1e-12 * np.abs(g).max()
    # the tangent's rim part, added on the plate's fixed pattern
    K_rim = plate.hessian(x) - plate.fast.hessian(x, [0.0 * rim.blocks(x)])
    assert abs(K_rim - K).max() <= 1e-12 * abs(K).max()
    # and the pattern does not change with the contact set
    assert np.array_equal(plate.hessian(x).indices, plate.hessian(0.0 * x).indices)


@pytest.mark.parametrize("element", ["p3-morley", "p3-argyris"])
def test_rim_contact_acts_on_the_circle_not_its_polygon(element):
    # w = delta + beta (r^2 - R_rim^2) lies in both elements' spaces and equals
    # delta on the rim circle exactly, so the penalty energy is k delta^2 pi R_rim
    # (1/2 k delta^2 times the circle's length 2 pi R_rim) to round-off. On the
    # mesh's chords, inside the circle where w is higher, it is 4 % lower here
    from fem.assembly import l2_project
    from fem.plate import FvKPlate

    R_rim, k, delta, beta = 0.6, 50.0, 0.01, 0.5
    mesh = sheet_mesh("disk", R, R_rim, 0.15)
    model = PlateModel(young_2d=3.0, poisson=NU, bending=0.01, edge_bending="free",
                       edge_inplane="free", rim_radius=R_rim, rim_height=0.0,
                       rim_stiffness=k, element=element)
    plate = FvKPlate(mesh, model)
    assert np.allclose(np.hypot(*plate.rim_points), R_rim, rtol=0, atol=1e-14)
    assert plate.rim.ds.sum() == pytest.approx(2 * np.pi * R_rim, rel=1e-13)
    x = np.zeros(plate.N)
    x[plate.w_dofs] = l2_project(plate.basis.split_bases()[1],
                                 lambda q: delta + beta * (q[0] ** 2 + q[1] ** 2 - R_rim**2))
    assert plate.rim.energy(x) == pytest.approx(k * delta**2 * np.pi * R_rim, rel=1e-9, abs=0)


# large deflection: clamped, in-plane immovable plate, h/R = 0.01, against the
# independent axisymmetric FvK solution (fem/axisymmetric.py: solve_bvp on the radial
# equations, no code shared with the plate)
H_PLATE = 0.01
Y_PLATE = 12 * (1 - NU**2) * D / H_PLATE**2


def _large_deflection_errors(mesh_sizes, load, value):
    from fem.axisymmetric import centre_deflection

    ref = centre_deflection(R, D, Y_PLATE, NU, **{load: value})
    errors = []
    for hs in mesh_sizes:
        mesh = sheet_mesh("disk", R, None, hs, core_size=hs / 4)
        model = PlateModel(young_2d=Y_PLATE, poisson=NU, bending=D, edge_bending="clamped",
                           edge_inplane="immovable",
                           pressure=value if load == "q" else 0.0,
                           force=value if load == "F" else None)
        res = solve_plate(mesh, model)
        assert res.success, res.message
        errors.append(abs(res.centre_deflection / ref - 1))
    return ref / H_PLATE, errors


@pytest.mark.parametrize(("load", "value"), [
    ("q", 0.4), pytest.param("q", 1.0, marks=pytest.mark.slow), ("q", 3.0), ("F", 1.0)])
def test_large_deflection_against_axisymmetric_reference(load, value):
    w0h, errors = _large_deflection_errors([0.05, 0.03], load, value)
    assert 0.5 <= w0h <= 2.0  # nonlinear: w0/h from 0.54 to 1.72
    assert errors[-1] < 0.005  # measured 0.24-0.38 %
    order = np.log(errors[0] / errors[1]) / np.log(0.05 / 0.03)
    assert order > 1.7  # observed 1.9-2.0


@pytest.mark.slow
@pytest.mark.parametrize(("load", "value"), [("F", 0.4), ("F", 3.0), ("q", 3.5)])
def test_large_deflection_fine_mesh(load, value):
    w0h, errors = _large_deflection_errors([0.02], load, value)
    assert 0.5 <= w0h <= 2.2
    assert errors[-1] < 0.005


def _inextensible_fraction(element, mesh_size, h=1e-4):
    """Membrane share of the energy when w is held at the cylinder x^2/2 (an
    inextensible mode: u_x = -x^3/6 makes eps = 0) and u relaxes, h/R = 1e-4."""
    from fem.plate import FvKPlate

    mesh = sheet_mesh("disk", R, None, mesh_size)
    model = PlateModel(young_2d=12 * (1 - NU**2) * D / h**2, poisson=NU, bending=D,
                       edge_bending="free", edge_inplane="free", element=element,
                       fix_deflection=True)
    plate = FvKPlate(mesh, model)
    x0 = np.zeros(plate.N)
    x0[plate.w_dofs] = plate.basis.split_bases()[1].project(lambda x: 0.05 * x[0] ** 2 / 2)
    res = solve_plate(mesh, model, x0=x0)
    assert res.success, res.message
    e = res.energy
    return e["stretch"] / (e["stretch"] + e["bend"])


def test_no_membrane_locking_with_p3_and_the_p2_baseline_locks():
    # measured: P3 ~1e-15 on every mesh; P2 0.72, 0.14, 0.010 at sizes 0.2, 0.1, 0.05
    p3 = [_inextensible_fraction("p3-morley", s) for s in (0.2, 0.1)]
    assert max(p3) < 1e-10
    p2 = [_inextensible_fraction("p2-morley", s) for s in (0.2, 0.1)]
    assert p2[0] > 0.5 and p2[1] < p2[0] / 3  # locks, and only refinement cures it


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="reads /proc (Linux)")
def test_meshing_leaves_sigpipe_ignored():
    # gmsh.initialize() resets SIGPIPE to "terminate"; a sweep whose worker died
    # was then killed by the worker's broken pipe. Python's own disposition is kept.
    def ignored():
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("SigIgn"):
                return bool(int(line.split()[1], 16) >> 12 & 1)  # bit of signal 13

    assert ignored()
    sheet_mesh("disk", 1.0, None, 0.5)
    assert ignored()


@pytest.mark.parametrize("push", ["deflection", "force"])
def test_a_load_step_shares_the_plate_and_equals_a_fresh_one(push):
    # FvKPlate.with_push (load steps on one mesh) against a plate built anew
    from dataclasses import replace

    from fem.plate import FvKPlate

    mesh = sheet_mesh("disk", R, 0.6, 0.2, push_radius=0.1)
    model = PlateModel(young_2d=3.0, poisson=NU, bending=0.01, edge_bending="free",
                       edge_inplane="free", rim_radius=0.6, rim_stiffness=50.0,
                       element="p3-argyris", **{push: 0.02})
    plate = FvKPlate(mesh, model)
    stepped = plate.with_push(replace(model, **{push: 0.05}))
    fresh = FvKPlate(mesh, replace(model, **{push: 0.05}))
    x = fresh.hold_push(0.01 * np.random.default_rng(4).standard_normal(fresh.N))
    assert np.array_equal(stepped.hold_push(x), fresh.hold_push(x))
    assert np.array_equal(stepped.free, fresh.free)
    assert sum(stepped.energy_terms(x).values()) == pytest.approx(
        sum(fresh.energy_terms(x).values()), rel=1e-13)
    assert np.abs(stepped.gradient(x) - fresh.gradient(x)).max() <= 1e-13
    assert stepped.fast is plate.fast and plate.model.__dict__[push] == 0.02
    with pytest.raises(ValueError, match=r"with_push changes the push's size only, "
                                         r"not \['bending'\]"):
        plate.with_push(replace(model, bending=0.02))


def test_full_sheet_rotation_is_an_exact_zero_mode_and_the_search_starts_above_it(monkeypatch):
    # u -> u + theta (-y, x) leaves the FvK energy unchanged (sym grad of it is
    # zero, w is untouched), so K r = 0 at any state on a full sheet with a free
    # in-plane edge; solve_plate starts its shift search at ROTATION_SHIFT, not
    # at the unshifted tangent that fails or succeeds on round-off. The mirror
    # half and an immovable edge have no such mode, but a plate off its rim
    # tilts freely about a held centre, so every plate starts there.
    from dataclasses import replace

    import dcone.newton
    from fem.plate import ROTATION_SHIFT, FvKPlate

    mesh = sheet_mesh("disk", R, 0.6, 0.15)
    model = PlateModel(young_2d=3.0, poisson=NU, bending=0.01, gaussian=-0.02,
                       edge_bending="free", edge_inplane="free", pressure=0.7,
                       element="p3-argyris")
    plate = FvKPlate(mesh, model)
    assert plate.has_rotation_mode
    x = 0.05 * np.random.default_rng(1).standard_normal(plate.N)
    # the field at the u dofs (point values of the Lagrange element at its
    # dof locations), each dof's component read off its basis function
    B = plate.basis
    comp = np.full(plate.N, -1)
    for i in range(B.Nbfun):
        v = np.abs(np.asarray(B.basis[i][0])).max(axis=(1, 2))  # (2,): the u part
        if v.max() > 0:
            comp[B.element_dofs[i]] = int(np.argmax(v))
    X, Y = B.doflocs
    r = np.where(comp == 0, -Y, np.where(comp == 1, X, 0.0))
    rf = r[plate.free]
    assert np.linalg.norm(rf) > 0.99 * np.linalg.norm(r)  # only the centre's u is held
    K = plate.hessian(x)
    assert np.linalg.norm(K @ rf) <= 1e-12 * abs(K).max() * np.linalg.norm(rf)
    immovable = FvKPlate(mesh, replace(model, edge_inplane="immovable"))
    assert not immovable.has_rotation_mode

    seen = {}
    real = dcone.newton.newton_minimize

    def spy(*args, **kwargs):
        seen["first_shift"] = kwargs.get("first_shift")
        return real(*args, **kwargs)

    monkeypatch.setattr(dcone.newton, "newton_minimize", spy)
    solve_plate(mesh, model, plate=plate, maxiter=2)
    assert seen["first_shift"] == ROTATION_SHIFT
    # and without it too: a plate off its rim has tilt modes
    solve_plate(mesh, immovable.model, plate=immovable, maxiter=2)
    assert seen["first_shift"] == ROTATION_SHIFT


def test_chord_steps_where_the_fold_slides(monkeypatch):
    # max_chord=None: CHORD_STEPS chord steps per Newton step on a plate with the
    # in-plane rotation mode (a fold free in azimuth), whatever its size; none
    # without the mode; an int is passed on
    from dataclasses import replace

    import dcone.newton
    import fem.plate as fp

    mesh = sheet_mesh("disk", R, 0.6, 0.3)
    model = PlateModel(young_2d=3.0, poisson=NU, bending=0.01, gaussian=-0.02,
                       edge_bending="free", edge_inplane="free", pressure=0.7,
                       element="p3-argyris")
    plate = fp.FvKPlate(mesh, model)
    immovable = fp.FvKPlate(mesh, replace(model, edge_inplane="immovable"))
    seen = []
    real = dcone.newton.newton_minimize

    def spy(*args, **kwargs):
        seen.append(kwargs["max_chord"])
        return real(*args, **kwargs)

    monkeypatch.setattr(dcone.newton, "newton_minimize", spy)
    assert plate.has_rotation_mode and not immovable.has_rotation_mode
    solve_plate(mesh, model, plate=plate, maxiter=2)
    solve_plate(mesh, immovable.model, plate=immovable, maxiter=2)
    solve_plate(mesh, model, plate=plate, maxiter=2, max_chord=7)
    assert seen == [fp.CHORD_STEPS, 0, 7]


def test_the_bending_energy_resolves_a_high_push_on_small_elements():
    # a thin plate (D = 1.6e-6, the paper's geometry at h/R = 1e-4) with the punch's
    # small elements (l ~ 4e-4) lifted to w ~ 3.6: K_bend annihilates a constant,
    # but as the quadratic form of the dofs themselves the bending energy lost
    # ~1e-8 of itself to round-off (f(x + d) - f(x) off g.d by ~1e-12 at |d| ~
    # 1e-14), and Newton's line search stalled on that noise
    from fem.plate import FvKPlate

    mesh = sheet_mesh("disk", 6.0, None, 1.0, core_size=4e-4, push_radius=4e-3)
    plate = FvKPlate(mesh, PlateModel(young_2d=1.15, poisson=NU, bending=1.6e-6))
    x = np.zeros(plate.N)
    iw = plate.basis.split_indices()[1]
    # a cone of slope 0.1 lifted by the push's height 3.6 a
    x[iw] = plate.basis.split_bases()[1].project(
        lambda p: 3.6 + 0.1 * np.sqrt(p[0] ** 2 + p[1] ** 2 + 1e-4))
    fun = plate.objective(x)
    y = x[plate.free]
    f0, g = fun(y, 1)
    d = np.random.default_rng(0).standard_normal(y.size) * 1e-12
    # g.d = 2.9e-15; the stretching energy's own round-off (eps f ~ 4e-19) is the
    # floor of the difference (measured before: off by 4e-14, the wrong sign)
    assert fun(y + d, 0) - f0 == pytest.approx(float(g @ d), rel=1e-2, abs=0)
