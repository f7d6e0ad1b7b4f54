"""Lattice against FEM on the small scene (R_p = 20, R = 13, h = 0.1, epsilon = 0.15).

Tolerances are the measured differences at this resolution, rounded up (FEM mesh
size 2 a; lattice a = 1 with its 1 a rim stand-off): push force 3.8 %, slope
along OP 8.7 %, aperture 6.2 %, elastic energy 5 %. They are a regression
guard for the comparison pipeline, not a convergence statement: the lattice at
R_p = 20 is itself coarse (h/a = 0.1, R/a = 13).
"""

import json

import pytest
from typer.testing import CliRunner

from compare.cli import app


@pytest.fixture(scope="module")
def small_comparison(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "small"
    res = CliRunner().invoke(app, ["compare", "--preset", "small", "--set", "fem.mesh_size=2.0",
                                   "--out", str(out), "--no-progress"])
    assert res.exit_code == 0, res.output
    return out, json.loads((out / "compare.json").read_text())


def test_compare_writes_both_runs_and_the_report(small_comparison):
    out, cmp = small_comparison
    for name in ("lattice/result.json", "fem/result.json", "compare.json", "report.md",
                 "profiles_OP.png", "bands.png", "density.png"):
        assert (out / name).exists(), name
    assert cmp["converged"] == {"lattice": True, "fem": True}
    assert set(cmp["fem_deficit_vs_hessian"]) == {"sector_band", "core", "rim_region",
                                                  "edge_region"}


def test_models_agree_on_the_small_scene(small_comparison):
    _, cmp = small_comparison
    m = cmp["measures"]
    assert m["lifted_regions"]["lattice"] == m["lifted_regions"]["fem"] == 1
    assert abs(m["epsilon"]["rel_diff"]) < 1e-3
    assert abs(m["push_force"]["rel_diff"]) < 0.06
    assert abs(m["profile_slope_OP"]["rel_diff"]) < 0.12
    assert abs(m["aperture_deg"]["rel_diff"]) < 0.10
    el = {k: m["energy.stretch"][k] + m["energy.bend"][k] for k in ("lattice", "fem")}
    assert el["fem"] == pytest.approx(el["lattice"], rel=0.08)
