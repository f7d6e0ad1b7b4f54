"""Smoke test of ``dcone bench --quick``: every run is listed, errors fall with gtol."""

import json

from typer.testing import CliRunner

from compare.cli import app


def test_bench_quick(tmp_path):
    res = CliRunner().invoke(app, ["bench", "--quick", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "bench.json").read_text())
    assert (tmp_path / "work_precision.png").stat().st_size > 1000
    assert {r["method"] for r in s["runs"]} == {"newton", "lbfgs", "cg"}
    assert len(s["runs"]) == 6  # converged or not, nothing dropped
    assert s["reference"]["force_norm_inf"] <= 1e-10
    newton = [r for r in s["runs"] if r["method"] == "newton"]
    # a tighter force tolerance gives a more accurate energy (measured 1.3e-2 -> 1.9e-4)
    assert newton[1]["energy_error"] < newton[0]["energy_error"]
    for r in s["runs"]:
        assert {"wall_seconds", "iterations", "function_evaluations", "converged"} <= set(r)
