"""Lattice against FEM on the small scene (R_p = 20, R = 13, h = 0.1, epsilon = 0.15).

Two kinds of test. The first run ``dcone compare`` on the small scene itself
(mirror half, mesh 2 a, the lattice's kappa_G) and check what the comparison
reports: the files, the modelling choices in which the two sides still differ,
the fold's direction modulo the hexagon, the shared contact height, and that a
plate given the continuum kappa_G is caught (the free edge's Gaussian curvature
changes sign: the edge condition M_nn = 0 gives kappa_nn = -(1 + kappa_G/D)
kappa_tt, so K_edge = -(1 + kappa_G / D) kappa_tt^2, negative for -(2/3) D,
positive for the lattice's -(4/3) D). These runs keep each model's own push and
rim, so they assert no agreement tolerance.

The second set compares the two at matched physics (docs/models.md, "The
difference budget"): the scene scaled by s in lattice spacings (every length x
s, h/a = 0.1 s), a flat punch of radius 2 s a glued to the sheet on both, the
lattice's kappa_G, the lattice's C_p/d^8 rim at its 1 a stand-off on the plate
(rim.model = potential), epsilon by the same contact-height rule, one fold on
both. The plate is the mirror half (its fold on y = 0) at mesh 1.5 s a with rim
elements of 1 a, started from the penalty plate's one-fold minimum lowered by
the stand-off (``fem.start = "penalty"``): from the developable start the
potential-rim plate falls into three lifted regions where the lattice keeps one. The
tolerances are the budget's: what the difference does as s grows, with its
reason, at s = 4 (fast) and s = 4, 5 (slow).
"""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from compare.cli import app
from compare.scene import figures
from compare.scene.config import load_scene, validate_scene
from compare.scene.run import run_or_reuse
from compare.studies.budget import MATCHED_PUSH_RADIUS, MEASURES, dimensionless, scaled
from compare.studies.comparison import compare_results, run_comparison

SMALL = ["--preset", "small", "--set", "fem.symmetry=mirror"]


def _compare(out, *extra):
    res = CliRunner().invoke(app, ["compare", *SMALL, *extra, "--out", str(out),
                                   "--no-progress"])
    assert res.exit_code == 0, res.output
    return json.loads((out / "compare.json").read_text())


@pytest.fixture(scope="module")
def small_comparison(tmp_path_factory):
    base = tmp_path_factory.mktemp("cmp")
    out = base / "matched"
    # the matched physics is compare's default: the plate gets the lattice's kappa_G
    cmp = _compare(out, "--set", "fem.mesh_size=2.0", "--set", "fem.refinement=fixed")
    # the same scene with the continuum kappa_G set (its own lattice run: ~6 s)
    mis = _compare(base / "continuum", "--set", "fem.mesh_size=2.0", "--set",
                   "fem.refinement=fixed", "--set",
                   "material.gaussian_modulus=continuum")
    return out, cmp, mis


def test_compare_writes_both_runs_and_the_report(small_comparison):
    out, cmp, _ = small_comparison
    for name in ("lattice/result.json", "fem/result.json", "compare.json", "report.md",
                 "profiles_OP.png", "bands.png", "density.png"):
        assert (out / name).exists(), name
    assert cmp["matched"] is True
    assert {d["choice"] for d in cmp["differences"]} >= {"rim", "push", "discretisation"}
    assert "κ_G" not in {d["choice"] for d in cmp["differences"]}
    assert cmp["converged"] == {"lattice": True, "fem": True}
    fem = json.loads((out / "fem" / "result.json").read_text())
    # the level's energy is the full sheet's (the mirror half doubled), as reported
    assert fem["continuation"][-1]["energy"] == pytest.approx(fem["energy"]["total"], rel=1e-12)
    # a mirror half has no azimuthal slide: plain Newton steps (fem.chord_steps = auto)
    assert fem["parameters"]["chord_steps"] == fem["continuation"][-1]["max_chord"] == 0
    assert fem["continuation"][-1]["chord_steps"] == 0
    assert set(cmp["fem_deficit_vs_hessian"]) == {"sector_band", "core", "rim_region",
                                                  "edge_region"}


def test_both_hold_one_fold_at_the_same_epsilon(small_comparison):
    # each model's own push and rim: no agreement is asserted here (the module
    # doc); the matched comparison is below
    _, cmp, _ = small_comparison
    m = cmp["measures"]
    assert m["lifted_regions"]["lattice"] == m["lifted_regions"]["fem"] == 1
    assert abs(m["epsilon"]["rel_diff"]) < 1e-3
    assert m["curvature.K_rim_over_K0"]["lattice"] < 0
    assert m["curvature.K_rim_over_K0"]["fem"] < 0  # negative at the rim in both


def test_a_mismatched_gaussian_modulus_is_caught(small_comparison):
    out, cmp, mis = small_comparison
    # the free edge's Gaussian curvature changes sign with kappa_G (module doc)
    matched = json.loads((out / "fem" / "result.json").read_text())
    other = json.loads((out.parent / "continuum" / "fem" / "result.json").read_text())
    assert matched["curvature_continuum"]["edge_region"]["int_K"] > 0
    assert other["curvature_continuum"]["edge_region"]["int_K"] < 0
    # and the sector band's int |K| leaves the lattice's
    d_matched = cmp["measures"]["curvature.sector_band.int_abs_K"]["rel_diff"]
    d_other = mis["measures"]["curvature.sector_band.int_abs_K"]["rel_diff"]
    # the continuum kappa_G moves the plate's sector int|K| away from the
    # lattice's by far more than the plate's own spread over meshes 2 / 1 / 0.7 a
    # (< 3 %, test_plate_side_is_mesh_converged): measured +0.25 (Argyris)
    assert d_other > d_matched
    assert d_other - d_matched > 0.2


@pytest.mark.slow
def test_plate_side_is_mesh_converged(tmp_path):
    # FEM meshes 2 / 1 / 0.7 a, each continued from the coarser ones, lattice kappa_G.
    # What the comparison reports at mesh 2 is the converged plate's: the
    # lattice-plate difference moves by no more than the plate itself does, so
    # what is left of it is no discretisation of the plate's.
    fem, diffs = [], []
    for size, cont in ((2.0, "[]"), (1.0, "[2.0]"), (0.7, "[2.0, 1.0]")):
        cmp = _compare(tmp_path / f"m{size}", "--set", f"fem.mesh_size={size}", "--set",
                       f"fem.continuation={cont}", "--set",
                       "material.gaussian_modulus=lattice")
        m = cmp["measures"]
        keys = ("push_force", "curvature.sector_band.int_abs_K")
        fem.append({k: m[k]["fem"] for k in keys})
        diffs.append({k: m[k]["rel_diff"] for k in keys})
    for k, tol in (("push_force", 0.01), ("curvature.sector_band.int_abs_K", 0.03)):
        v = [f[k] for f in fem]
        assert max(v) - min(v) < tol * abs(v[-1]), (k, v)
    # and the difference it leaves is model difference: the plate's spread over
    # the meshes is a small part of it (measured 5 % of the force's, 21 % of int|K|'s)
    for k, part in (("push_force", 0.1), ("curvature.sector_band.int_abs_K", 0.3)):
        d = [x[k] for x in diffs]
        assert max(d) - min(d) < part * min(abs(x) for x in d), (k, d)


def test_the_fold_axis_is_compared_modulo_the_hexagon(small_comparison):
    _, cmp, _ = small_comparison
    m = cmp["measures"]["buckled_axis_deg"]
    # the mirror half holds the plate's fold on the corner axis y = 0; the lattice's
    # sits 7.5 deg off it: an absolute difference, not (0 - 7.5) / 7.5 = -1
    assert m["fem"] == pytest.approx(0.0, abs=1e-9)
    assert m["lattice"] == pytest.approx(7.5, abs=0.5)
    assert "rel_diff" not in m
    assert m["abs_diff_deg"] == pytest.approx(m["lattice"], abs=1e-6)
    assert "rel_diff" not in cmp["measures"]["takeoff_deg"]


def test_the_op_profiles_share_the_contact_height(small_comparison, tmp_path, monkeypatch):
    # both finished runs copied: run_comparison reuses them and only redraws
    out, _, _ = small_comparison
    for name in ("lattice", "fem"):
        shutil.copytree(out / name, tmp_path / name)
    figs = {}
    save = figures._save

    def keep(fig, path):
        figs[Path(path).name] = fig
        return save(fig, path)

    monkeypatch.setattr(figures, "_save", keep)
    scene = load_scene(preset="small", overrides=[
        "fem.symmetry=mirror", "fem.mesh_size=2.0", "material.gaussian_modulus=lattice"])
    run_comparison(scene, tmp_path)
    ax = figs["profiles_OP.png"].axes[0]
    lines = {ln.get_label().split()[0]: ln.get_xydata() for ln in ax.lines}
    lat, fem = lines["lattice"], lines["fem"]
    # the tips: eps R = 1.95 a above the contact height in both (were 0.84 and 1.95)
    assert lat[0, 1] == pytest.approx(0.15 * 13, abs=0.05)
    assert fem[0, 1] == pytest.approx(lat[0, 1], abs=0.05)
    # and the cones agree at the rim, where both touch it (measured -0.13 and -0.02 a)
    at_rim = [np.interp(13.0, d[:, 0], d[:, 1]) for d in (lat, fem)]
    assert at_rim[1] == pytest.approx(at_rim[0], abs=0.2)
    assert "contact" in ax.get_ylabel()


HEX = dict(parameters=dict(shape="hexagon"))


def _axis(a, b, **kw):
    lat = dict(HEX, buckled_axis_deg=a, **{k: v[0] for k, v in kw.items()})
    fem = dict(HEX, buckled_axis_deg=b, **{k: v[1] for k, v in kw.items()})
    return compare_results(lat, fem)["measures"]


def test_axes_differ_by_the_nearest_symmetry_image():
    # the hexagon's corners at 0, 60, ... deg: rotations by 60 deg, mirrors about
    # the corner and the edge axes (0, 30, 60, ... deg)
    assert _axis(7.5, -6.6)["buckled_axis_deg"]["abs_diff_deg"] == pytest.approx(0.9)
    for image in (7.5, -7.5, 52.5, 67.5, 187.5, -172.5, 127.5):
        assert _axis(7.5, image)["buckled_axis_deg"]["abs_diff_deg"] == pytest.approx(0, abs=1e-9)
    assert _axis(7.5, 37.5)["buckled_axis_deg"]["abs_diff_deg"] == pytest.approx(15.0)
    assert _axis(0.0, 30.0)["buckled_axis_deg"]["abs_diff_deg"] == pytest.approx(30.0)
    rng = np.random.default_rng(0)
    for a, b in rng.uniform(-180, 180, (50, 2)):
        d = _axis(a, b)["buckled_axis_deg"]["abs_diff_deg"]
        assert 0 <= d <= 30 + 1e-9
    m = _axis(7.5, None)["buckled_axis_deg"]
    assert m["abs_diff_deg"] is None and "rel_diff" not in m


def test_angles_are_absolute_differences_in_degrees():
    m = _axis(7.5, -7.5, aperture_deg=(75.6, 64.0), takeoff_deg=([329.7, 45.3], [314.7, 30.3]))
    assert m["aperture_deg"] == dict(lattice=75.6, fem=64.0, abs_diff_deg=pytest.approx(11.6))
    # the FEM's take-off points are the mirror image of the lattice's
    assert m["takeoff_deg"]["abs_diff_deg"] == pytest.approx([0.0, 0.0], abs=1e-9)
    for key in ("aperture_deg", "takeoff_deg", "buckled_axis_deg"):
        assert "rel_diff" not in m[key]
    assert m["push_force"]["rel_diff"] is None  # other measures keep theirs


# --- matched physics (module doc) -----------------------------------------------------

MATCHED_MESH = 1.5  # the plate's bulk element size, in units of s a
MATCHED_RIM_SIZE = 1.0  # its rim elements (a): the potential's 1 a stand-off
KINDS = {name: kind for name, _, kind in MEASURES}


def matched_docs(s: int, deflection: float = 0.15) -> tuple[dict, dict]:
    """The lattice's and the plate's scene of the small scene at resolution ``s``,
    matched physics: the budget's lattice step, and the plate with its rim, modulus
    and push, started from the penalty plate's minimum (``fem.start = "penalty"``)."""
    base = load_scene(preset="small").model_dump()
    base["push"]["radius"] = MATCHED_PUSH_RADIUS
    base["push"]["deflection"] = deflection
    lat = scaled(base, s)
    lat["model"] = "lattice"
    fem = json.loads(json.dumps(lat))
    fem["model"] = "fem"
    fem["rim"]["model"] = "potential"
    fem["material"]["gaussian_modulus"] = "lattice"
    fem["fem"].update(mesh_size=MATCHED_MESH * s, refinement="fixed", symmetry="mirror",
                      rim_size=MATCHED_RIM_SIZE, start="penalty")
    return lat, fem


def matched_pair(base: Path, s: int, deflection: float = 0.15) -> dict:
    """Both models at matched physics: their results and d = (lattice - plate)/|plate|
    per budget measure (degrees for the apertures)."""
    lat_doc, fem_doc = matched_docs(s, deflection)
    tag = f"s{s}_eps{deflection:g}"
    lat, _ = run_or_reuse(validate_scene(lat_doc), base / f"lattice_{tag}")
    fem, _ = run_or_reuse(validate_scene(fem_doc), base / f"fem_{tag}")
    a, b = dimensionless(lat), dimensionless(fem)
    d = {n: (a[n] - b[n]) if KINDS[n] == "angle" else (a[n] - b[n]) / abs(b[n])
         for n in KINDS if a[n] is not None and b[n]}
    return dict(lattice=lat, fem=fem, d=d)


@pytest.fixture(scope="module")
def matched_s4(tmp_path_factory):
    return matched_pair(tmp_path_factory.mktemp("matched"), 4)


def test_matched_physics_is_matched(matched_s4):
    lat, fem = matched_s4["lattice"], matched_s4["fem"]
    assert lat["converged"] and fem["converged"]
    assert lat["lifted_regions"] == fem["lifted_regions"] == 1
    assert fem["parameters"]["rim_model"] == "potential"
    # started from the penalty plate's minimum on the same mesh (fem.start = "penalty")
    first = fem["continuation"][0]
    assert first["stage"] == "penalty start" and first["converged"]
    assert first["dofs"] == fem["counts"]["dofs"]
    # epsilon by one rule on both (the rim-force-weighted contact height), and the
    # stand-off by one rule (C_p calibrated to rim.distance within 5 %)
    assert fem["epsilon"] == pytest.approx(lat["epsilon"], rel=1e-3)
    for r in (lat, fem):
        assert r["min_rim_distance"] == pytest.approx(1.0, rel=0.06)
    assert fem["parameters"]["push_radius"] == lat["parameters"]["push_radius"] == 8.0


def test_the_penalty_start_keeps_one_fold(tmp_path):
    # fem.start = "penalty" on the matched plate at s = 4, a coarse mesh (3 s a):
    # the penalty plate is solved first on the same mesh and recorded, and the
    # potential-rim plate started from it keeps its one fold (measured: penalty
    # stage 43 iterations, E 0.1060; then 20 iterations, E 0.1093, one lifted
    # region, ~21 s). From the developable start the same plate falls into three
    # lifted regions (E 0.0835, 116 iterations); at s = 1-3, where the lattice
    # also holds three, the penalty start falls into them as well.
    _, doc = matched_docs(4)
    doc["fem"]["mesh_size"] = 3.0 * 4
    fem, _ = run_or_reuse(validate_scene(doc), tmp_path / "fem")
    assert fem["converged"] and fem["lifted_regions"] == 1
    stage, solve = fem["continuation"]
    assert stage["stage"] == "penalty start" and stage["rim_model"] == "penalty"
    assert stage["converged"] and stage["iterations"] > 0 and stage["lowered_by"] == 1.0
    assert stage["dofs"] == solve["dofs"] == fem["counts"]["dofs"]
    assert stage["energy"] == pytest.approx(0.1060, rel=0.01)
    assert fem["iterations"] == stage["iterations"] + solve["iterations"]
    assert solve["energy"] == pytest.approx(fem["energy"]["total"], rel=1e-12)


def test_models_agree_at_matched_physics(matched_s4):
    # d = (lattice - plate)/|plate| at s = 4. Measured at s = 4 / 5 / 6 (the
    # plate's mesh error at 1.5 s a, against 0.75 s a: 0.4 % in force and bending):
    # push force -8.1 / -7.8 / -7.8 %, bending -4.9 / -4.6 / -4.4 %, stretching
    # -10.0 / -9.8 / -10.0 %, slope on OP +3.1 / +4.6 / +3.3 %, sector int|K|
    # -4.1 / -3.6 / -4.6 %, the force-peak aperture +0.4 / +0.2 / +0.6 deg, the gap
    # aperture +4.3 / +4.5 / +4.6 deg. They plateau in s, so each tolerance is the
    # plateau with a margin of twice its spread and the plate's mesh error, not a
    # convergence bound. The sign is the criterion: the lattice is softer. The FvK
    # plate's small-slope kinematics (kappa = grad grad w, strain with 1/2 grad w
    # grad w) over-estimates the bending of a cone by 1/cos^2 of its slope: the ideal
    # inextensible cone's force at epsilon = 0.15 is 12 % below its small-slope
    # value; and the difference shrinks with epsilon (the slow test).
    d = matched_s4["d"]
    assert -0.10 < d["push_force"] < -0.06
    assert -0.065 < d["energy_bend"] < -0.03
    assert -0.13 < d["energy_stretch"] < -0.07
    assert abs(d["slope_OP"]) < 0.06
    # the plate's angle-deficit int|K| on its own mesh moves by ~3 % with it
    assert abs(d["sector_int_abs_K"]) < 0.07
    assert abs(d["aperture_force_deg"]) < 1.5  # the 2 deg, met
    assert 2.0 < d["aperture_deg"] < 6.5


@pytest.mark.slow
def test_the_matched_difference_by_resolution_and_slope(matched_s4, tmp_path):
    # s = 4 against 5, and epsilon = 0.15 against 0.1 at s = 4 (about 3 min)
    s5 = matched_pair(tmp_path, 5)
    thin = matched_pair(tmp_path, 4, 0.1)
    d4, d5, d_eps = matched_s4["d"], s5["d"], thin["d"]
    assert s5["lattice"]["lifted_regions"] == s5["fem"]["lifted_regions"] == 1
    assert thin["lattice"]["lifted_regions"] == thin["fem"]["lifted_regions"] == 1
    # the force does not fall with s (measured -8.1 / -7.8 %): a plateau, within
    # the plate's mesh error plus the lattice's own change from s = 4 to 5 (0.1 %)
    assert abs(d5["push_force"] - d4["push_force"]) < 0.01
    assert d5["push_force"] < -0.06
    # the bending energy's falls slowly (-4.9 / -4.6 %), the rim potential's with
    # the stand-off's share a / R (-12.5 / -10.6 %)
    assert abs(d5["energy_bend"]) < abs(d4["energy_bend"]) + 0.002
    assert abs(d5["energy_rim"]) < abs(d4["energy_rim"]) - 0.01
    assert abs(d5["aperture_force_deg"]) < 1.5
    # and both fall with the slope (epsilon 0.15 -> 0.1: force -8.1 -> -6.1 %,
    # bending -4.9 -> -3.1 %): the plate's small-slope error grows with it
    assert abs(d_eps["push_force"]) < abs(d4["push_force"]) - 0.01
    assert abs(d_eps["energy_bend"]) < abs(d4["energy_bend"]) - 0.01
