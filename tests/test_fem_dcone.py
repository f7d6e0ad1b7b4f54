"""The FEM d-cone at the paper's parameters (lattice-equivalent plate)."""

import numpy as np
import pytest

from compare.scene.config import load_scene
from compare.scene.run import run_scene


@pytest.fixture(scope="module")
def fem_paper():
    scene = load_scene(preset="paper", model="fem",
                       overrides=["fem.mesh_size=6.0", "fem.refinement=fixed"])
    return run_scene(scene)


def test_fem_paper_dcone_converges_with_one_fold(fem_paper):
    result, surface = fem_paper
    assert result["converged"], result["message"]
    assert result["lifted_regions"] == 1
    assert min(result["hessian_lowest_eigenvalues"]) > -1e-10
    assert result["epsilon"] == pytest.approx(0.095, rel=1e-9)
    # the paper's -0.092 (Fig. 2; lattice -0.0930), for the punch and the Argyris
    # plate at mesh 6 as for a Morley plate with a held point (-0.0905 at mesh 4)
    assert result["profile_slope_OP"] == pytest.approx(-0.092, abs=0.005)
    # the rim carries the push (reaction measured 1.114e-3 k a with a held point;
    # lattice 1.106e-3)
    assert result["push_force"] > 0
    assert abs(result["curvature"]["deficit_sum"]) < 1e-10
    # the sheet does not pass through the rim: penalty penetration far below h
    ref, pts = surface["reference"], surface["points"]
    on_rim = np.abs(np.hypot(ref[:, 0], ref[:, 1]) - 38.0) < 1e-9
    assert on_rim.sum() > 50
    assert pts[on_rim, 2].max() < 1e-3 * 0.102


@pytest.mark.slow
def test_rim_penalty_does_not_change_the_answer():
    # the stated rule k = 1e4 D / l^3 against 10x stiffer and 10x softer: the
    # reaction and energies agree within 0.5 % (the penetration ~ 1/k stays far below h)
    out = {}
    for factor in (0.1, 1.0, 10.0):
        scene = load_scene(preset="small", model="fem", overrides=["fem.mesh_size=2.0"])
        from fem.dcone import plate_material

        D = plate_material(scene.params())["bending"]
        k = factor * 1e4 * D / (2.0 / 3) ** 3
        scene = load_scene(preset="small", model="fem",
                           overrides=["fem.mesh_size=2.0", f"rim.stiffness={k}"])
        result, _ = run_scene(scene)
        assert result["converged"], result["message"]
        out[factor] = result
    for factor in (0.1, 10.0):
        assert out[factor]["push_force"] == pytest.approx(out[1.0]["push_force"], rel=5e-3)
        assert out[factor]["energy"]["total"] == pytest.approx(out[1.0]["energy"]["total"],
                                                               rel=5e-3)


@pytest.mark.slow
def test_mirror_symmetry_on_the_same_mesh():
    # the half sheet against the full sheet on the exactly mirrored mesh
    # (disk of radius 52, mesh size 4): measured 18.5 s / 19.9k dofs against
    # 57 s / 39.5k dofs; the unconstrained solve from the same start ends in an
    # asymmetric local minimum 0.5 % higher in energy (axis -0.51 deg), so the
    # mirror state is admissible and lower: d-cone minima are not unique here.
    # Both from the lattice's start half-width 1.0: from the plate's 0.7 the
    # mirror half stops in a minimum 2.1 % higher (1.7368e-3 against 1.7011e-3;
    # the full sheet reaches the same 1.7093e-3 from either) - which minimum a
    # start finds depends on the scene (docs/models.md)
    from compare.scene.run import run_fem
    from fem.dcone import core_size
    from fem.mesh import mirrored_mesh, sheet_mesh

    base = ["sheet.shape=disk", "sheet.size=52", "fem.mesh_size=4.0", "start.half_width=1.0",
            "fem.refinement=fixed"]
    half = load_scene(preset="paper", model="fem", overrides=[*base, "fem.symmetry=mirror"])
    rm, _ = run_fem(half)
    # the half scene's own mesh (rim at mesh/3, the punch's circle and core size)
    full_mesh = mirrored_mesh(sheet_mesh("disk", 52.0, 38.0, 4.0, 4.0 / 3, core_size(half.params()),
                                         half=True, push_radius=half.push_radius()))
    full = load_scene(preset="paper", model="fem", overrides=[*base, "start.fold_angle=0.0"])
    rf, _ = run_fem(full, mesh=full_mesh)
    assert rm["converged"] and rf["converged"]
    assert rm["counts"]["vertices"] == rf["counts"]["vertices"]
    assert rm["parameters"]["dofs"] < 0.55 * rf["parameters"]["dofs"]
    el = {k: r["energy"]["stretch"] + r["energy"]["bend"] for k, r in (("m", rm), ("f", rf))}
    assert el["m"] <= el["f"] * (1 + 1e-9)
    assert rm["push_force"] == pytest.approx(rf["push_force"], rel=0.06)
    assert rm["hessian_lowest_eigenvalues"][0] > 1e-9  # no rotation zero mode


def test_relax_membrane_is_the_exact_in_plane_minimiser():
    # stretching is quadratic in u at fixed w: one solve zeroes the u gradient
    from fem.dcone import developable_start, plate_material
    from fem.mesh import sheet_mesh
    from fem.plate import FvKPlate, PlateModel

    scene = load_scene(preset="small", model="fem")
    R = scene.rim.radius
    mesh = sheet_mesh("hexagon", 20.0, R, 3.0, 1.0, 1.0)
    model = PlateModel(**plate_material(scene.params()), deflection=0.15 * R, rim_radius=R,
                       rim_stiffness=1.0)
    plate = FvKPlate(mesh, model)
    x0 = developable_start(plate, scene.params())
    x1 = plate.relax_membrane(x0)
    is_u = np.ones(plate.N, dtype=bool)
    is_u[plate.w_dofs] = False
    g0, g1 = plate.gradient(x0), plate.gradient(x1)
    free_u = plate.free[is_u[plate.free]]
    assert np.max(np.abs(g1[free_u])) < 1e-9 * np.max(np.abs(g0[free_u]))
    np.testing.assert_array_equal(x1[plate.w_dofs], x0[plate.w_dofs])
    e0, e1 = (sum(plate.energy_terms(x).values()) for x in (x0, x1))
    assert e1 < e0



def test_multistart_continues_the_lowest_minimum():
    # fem.start_half_widths: the first level is solved from each start and the
    # lowest converged minimum is the answer (one level: the reported energy)
    scene = load_scene(preset="small", model="fem", overrides=[
        "fem.mesh_size=5.0", "fem.symmetry=mirror", "fem.start_half_widths=[0.4, 1.1]",
        "fem.refinement=fixed"])
    result, _ = run_scene(scene)
    assert result["converged"], result["message"]
    starts = result["continuation"][0]["starts"]
    assert [s["half_width"] for s in starts] == [0.7, 0.4, 1.1]
    lowest = min(s["energy"] for s in starts if s["converged"])
    assert result["energy"]["total"] == pytest.approx(lowest, rel=1e-12)
    assert result["iterations"] == sum(s["iterations"] for s in starts)


@pytest.mark.slow
def test_load_continuation_in_the_push():
    # the small scene at 40 % and 70 % of its push, then at the push, on one mesh.
    # It reaches a minimum, but not the direct solve's: measured two lifted regions,
    # 1.0 % higher in energy (docs/models.md, "Solver"), so the count is not asserted
    scene = load_scene(preset="small", model="fem", overrides=[
        "fem.mesh_size=3.0", "fem.symmetry=mirror", "fem.load_steps=[0.4, 0.7]",
        "fem.refinement=fixed"])
    result, _ = run_scene(scene)
    assert result["converged"], result["message"]
    steps = result["continuation"]
    assert [s["load_fraction"] for s in steps] == [0.4, 0.7, 1.0]
    assert all(s["converged"] for s in steps)
    # the energy of a pushed sheet grows with the push (~ epsilon^2 for a d-cone)
    e = [s["energy"] for s in steps]
    assert e[0] < e[1] < e[2] == pytest.approx(result["energy"]["total"], rel=1e-12)
    assert result["epsilon"] == pytest.approx(0.15, rel=1e-9)
    assert min(result["hessian_lowest_eigenvalues"]) > -1e-10
    assert result["iterations"] == sum(s["iterations"] for s in steps)


def test_load_steps_are_checked():
    from compare.scene.config import ConfigError

    with pytest.raises(ConfigError, match=r"fem.load_steps = \[0.5, 0.3\] must be fractions "
                                          r"of the push increasing in \(0, 1\)"):
        load_scene(preset="small", model="fem", overrides=["fem.load_steps=[0.5, 0.3]"])


def test_the_potential_rim_follows_the_lattices_rules():
    # the plate with the lattice's C_p / d^8 rim: calibrated to the lattice's
    # stand-off rule and pushed to epsilon measured from the force-weighted
    # contact height, as lattice.dcone does (tolerances: the passes' own)
    from fem.dcone import DISTANCE_TOL, EPS_TOL

    scene = load_scene(preset="small", model="fem",
                       overrides=["rim.model=potential", "fem.symmetry=mirror",
                                  "fem.refinement=fixed"])
    r, _ = run_scene(scene)
    assert r["converged"], r["message"]
    assert abs(r["epsilon"] - 0.15) <= EPS_TOL * 0.15
    assert abs(r["min_rim_distance"] - 1.0) <= DISTANCE_TOL
    # the sheet rests below the rim circle, about a stand-off down
    assert -1.5 < r["z_contact"] < -0.5
    assert r["energy"]["rim"] > 0 and r["hessian_lowest_eigenvalues"][0] > 0
    passes = r["history"][-1]["rim_passes"]
    assert len(passes) >= 2 and passes[-1]["epsilon"] == r["epsilon"]
