"""Hard cases: each converges to a verified state or fails with a clear message."""

import json

import pytest
from typer.testing import CliRunner

from compare.cli import app

runner = CliRunner()


def _run(tmp_path, args):
    out = tmp_path / "run"
    res = runner.invoke(app, ["run", *args, "--out", str(out), "--no-progress"])
    return res, (json.loads((out / "result.json").read_text()) if out.exists() else None)


def test_lattice_at_large_deflection(tmp_path):
    # epsilon = 0.2 on the small sheet: measured 77 iterations, one fold, eigenvalues >= 0
    res, r = _run(tmp_path, ["--preset", "small", "--set", "push.deflection=0.2"])
    assert res.exit_code == 0, res.output
    assert r["converged"] and r["lifted_regions"] == 1
    assert r["force_norm_inf"] <= 1e-8
    assert min(r["hessian_lowest_eigenvalues"]) > -1e-10
    assert r["epsilon"] == pytest.approx(0.2, rel=1e-4)


@pytest.mark.slow
def test_fem_on_a_coarse_mesh(tmp_path):
    # mesh size 8 (rim elements 2.7 a): measured 112 iterations, one fold
    res, r = _run(tmp_path, ["--preset", "paper", "--model", "fem", "--set", "fem.mesh_size=8.0"])
    assert res.exit_code == 0, res.output
    assert r["converged"] and r["lifted_regions"] == 1


@pytest.mark.slow
def test_fem_very_thin_sheet_fails_clearly(tmp_path):
    # h/R = 1e-4 on a mesh far too coarse for its boundary layers: measured no
    # convergence in 200 Newton iterations (||F|| 6.5e-6); it must say so
    res, r = _run(tmp_path, ["--preset", "paper", "--model", "fem", "--set",
                             "sheet.thickness=0.0038", "--set", "fem.mesh_size=4.0",
                             "--set", "fem.symmetry=mirror", "--set", "sheet.shape=disk",
                             "--set", "sheet.size=52"])
    if r["converged"]:
        assert res.exit_code == 0
        assert min(r["hessian_lowest_eigenvalues"]) > -1e-10
    else:
        assert res.exit_code == 1
        assert r["message"].startswith("iteration limit reached") or "cannot" in r["message"]
        assert "NOT converged" in res.output
