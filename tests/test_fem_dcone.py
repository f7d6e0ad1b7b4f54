"""The FEM d-cone at the paper's parameters (lattice-equivalent plate)."""

import numpy as np
import pytest

from compare.config import load_scene
from compare.run import run_scene


@pytest.fixture(scope="module")
def fem_paper():
    scene = load_scene(preset="paper", model="fem", overrides=["fem.mesh_size=4.0"])
    return run_scene(scene)


def test_fem_paper_dcone_converges_with_one_fold(fem_paper):
    result, surface = fem_paper
    assert result["converged"], result["message"]
    assert result["lifted_regions"] == 1
    assert min(result["hessian_lowest_eigenvalues"]) > -1e-10
    assert result["epsilon"] == pytest.approx(0.095, rel=1e-9)
    # measured -0.0905 (lattice -0.0930, paper -0.092) on this coarse mesh
    assert result["profile_slope_OP"] == pytest.approx(-0.092, abs=0.005)
    # the rim carries the push (reaction measured 1.114e-3 k a; lattice 1.106e-3)
    assert result["push_force"] > 0
    assert abs(result["curvature"]["deficit_sum"]) < 1e-10
    # the sheet does not pass through the rim: penalty penetration far below h
    ref, pts = surface["reference"], surface["points"]
    on_rim = np.abs(np.hypot(ref[:, 0], ref[:, 1]) - 38.0) < 1e-9
    assert on_rim.sum() > 50
    assert pts[on_rim, 2].max() < 1e-3 * 0.102
