"""dcone apertures: the linear fit with intervals and its verdict, the point lists,
the command's bad input, and the quick study end to end (slow)."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from compare.cli import app
from compare.studies.apertures import (
    FULL,
    QUICK,
    apertures_points,
    approach_verdict,
    linear_fit,
)

runner = CliRunner()


def test_linear_fit_recovers_a_known_intercept_inside_its_interval():
    rng = np.random.default_rng(3)
    x = np.linspace(0.5, 0.75, 7)
    y = 139.0 - 60.0 * x + 0.5 * rng.standard_normal(len(x))
    fit = linear_fit(x, y)
    lo, hi = fit["intercept_ci"]
    assert lo <= 139.0 <= hi
    assert fit["slope_ci"][0] <= -60.0 <= fit["slope_ci"][1]
    assert fit["n"] == 7
    assert approach_verdict(fit, 139.0, "°").startswith("approaches")


def test_exact_line_has_a_zero_width_interval():
    x = np.array([0.5, 0.6, 0.7])
    fit = linear_fit(x, 2.0 + 3.0 * x)
    assert fit["intercept"] == pytest.approx(2.0, abs=1e-10)
    assert fit["intercept_ci"][1] - fit["intercept_ci"][0] == pytest.approx(0, abs=1e-8)


def test_a_biased_series_stays_away():
    rng = np.random.default_rng(4)
    x = np.linspace(0.5, 0.75, 7)
    y = 120.0 - 20.0 * x + 0.2 * rng.standard_normal(len(x))  # → 120, not 139
    v = approach_verdict(linear_fit(x, y), 139.0, "°")
    assert v.startswith("stays away by -")
    assert "139" in v


def test_too_few_points_give_no_fit_and_say_so():
    assert linear_fit([0.5, 0.6], [1.0, 2.0]) is None
    assert linear_fit([0.5, 0.6, 0.7], [1.0, None, np.nan]) is None
    assert linear_fit([0.5, 0.5, 0.5], [1.0, 2.0, 3.0]) is None  # a single x
    assert approach_verdict(None, 139.0).startswith("too few")
    fit = linear_fit([0.5, 0.6, 0.7], [1.0, 2.0, 3.1])
    assert approach_verdict(fit, None) == "no ideal value to compare with"


def _keys(spec):
    return [(p["model"], p["h"], p["R"], p["R_p"]) for p, _ in apertures_points(spec)]


def test_quick_points():
    assert _keys(QUICK) == [("ideal", 0.1, 13.0, 20.0), ("lattice", 0.2, 13.0, 20.0),
                            ("lattice", 0.14, 13.0, 20.0), ("lattice", 0.1, 13.0, 20.0)]


def test_full_points():
    pts = apertures_points(FULL)
    keys = _keys(FULL)
    assert len(keys) == len(set(keys)) == 5 + 7 + 4 + 5
    ideal = [k for k in keys if k[0] == "ideal"]
    assert sorted(k[2] for k in ideal) == [20.0, 25.0, 30.0, 38.0, 43.0]
    lat = [k for k in keys if k[0] == "lattice"]
    assert [k[1] for k in lat if k[2] == 38.0] == [0.2, 0.15, 0.102, 0.07, 0.05, 0.035, 0.025]
    assert sorted(k[2] for k in lat if k[1] == 0.102) == [20.0, 25.0, 30.0, 38.0, 43.0]
    rp_over_r = sorted(60 / k[2] for k in lat if k[1] == 0.102)
    assert rp_over_r[0] == pytest.approx(1.395, abs=1e-3) and rp_over_r[-1] == 3.0
    fem = [(p, sc) for p, sc in pts if p["model"] == "fem"]
    assert [p["h"] / p["R"] for p, _ in fem] == pytest.approx([1e-2, 3e-3, 1e-3, 3e-4, 1e-4])
    for _, sc in fem:
        assert sc.fem.symmetry == "mirror" and sc.push.deflection == 0.095
        assert sc.fem.refinement == "adaptive" and sc.fem.maxiter == 400
    # the plate points are dcone scaling's own scenes: one study reuses the other's runs
    from compare.scene.sweep import point_hash
    from compare.studies.scaling import FULL as SCALING
    from compare.studies.scaling import scaling_points

    shared = {point_hash(sc) for p, sc in scaling_points(SCALING) if p["model"] == "fem"}
    assert {point_hash(sc) for _, sc in fem} <= shared
    for _, sc in pts:
        assert sc.sheet.size == 60


def test_bad_executor_exits_2(tmp_path):
    res = runner.invoke(app, ["apertures", "--quick", "--out", str(tmp_path / "o"),
                              "--executor", "bad", "--no-progress"])
    assert res.exit_code == 2
    assert "error" in res.output


def test_unwritable_out_exits_2(tmp_path):
    f = tmp_path / "a-file"
    f.write_text("x")
    res = runner.invoke(app, ["apertures", "--quick", "--out", str(f / "sub"), "--no-progress"])
    assert res.exit_code == 2


@pytest.mark.slow
def test_quick_study_end_to_end(tmp_path):
    out = tmp_path / "ap"
    res = runner.invoke(app, ["apertures", "--quick", "--out", str(out), "--no-progress"])
    assert res.exit_code == 0, res.output
    for name in ("apertures.json", "apertures.csv", "apertures.png", "report.md"):
        assert (out / name).exists()
    s = json.loads((out / "apertures.json").read_text())
    assert [r["status"] for r in s["rows"]] == ["done"] * 4
    ideal = s["rows"][0]
    assert ideal["model"] == "ideal" and ideal["exact_aperture_deg"] > 130
    for r in s["rows"][1:]:
        assert r["ln_R_over_Rc"] == pytest.approx(np.log(r["R"] / r["h"]) / 3)
        assert sum(r[f"{t}_share"] for t in ("stretch", "bend", "rim")) == pytest.approx(
            1, abs=1e-6)
    fit = s["fits"]["lattice"]["aperture_force_deg"]
    assert fit["linear"]["n"] == 3
    assert "lattice" in s["verdict"] and "fem" not in s["verdict"]
    assert "Verdict" in (out / "report.md").read_text()
    again = runner.invoke(app, ["apertures", "--quick", "--out", str(out), "--no-progress"])
    assert again.exit_code == 0  # every point reused
