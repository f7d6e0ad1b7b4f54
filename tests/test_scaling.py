"""dcone scaling: power-law fits with confidence intervals, which points are fitted,
the study's point list, the claim verdict, and a small study end to end."""

import csv
import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from scipy import stats

from compare.scene.output import SURFACE
from compare.studies.scaling import (
    FULL,
    MEASURES,
    QUICK,
    claim_verdict,
    collect,
    compare_models,
    fem_sizes,
    fit_all,
    fit_band,
    not_fitted_reason,
    power_law_fit,
    run_scaling,
    scaling_figure,
    scaling_points,
    series_fits,
    write_scaling,
)


def test_exact_power_law_is_recovered():
    x = np.geomspace(1e-4, 1e-2, 6)
    fit = power_law_fit(x, -2.5 * x ** (1 / 3))  # the sign is dropped: |y| is fitted
    assert fit["exponent"] == pytest.approx(1 / 3, abs=1e-12)
    assert fit["prefactor"] == pytest.approx(2.5, rel=1e-10)
    assert fit["exponent_ci"][0] == pytest.approx(fit["exponent_ci"][1], abs=1e-10)
    assert fit["n"] == 6 and fit["x_range"] == pytest.approx((1e-4, 1e-2))
    lo, hi = fit_band(fit, x)
    assert lo == pytest.approx(2.5 * x ** (1 / 3), rel=1e-9)
    assert hi == pytest.approx(2.5 * x ** (1 / 3), rel=1e-9)


def test_interval_is_the_student_t_interval_of_the_log_log_slope():
    # y = 3 x^0.4 times fixed factors: the interval by hand, n - 2 = 4 degrees of freedom
    x = np.geomspace(1e-4, 1e-2, 6)
    y = 3.0 * x**0.4 * np.exp([0.03, -0.02, 0.05, -0.04, 0.01, 0.0])
    fit = power_law_fit(x, y)
    lx, ly = np.log(x), np.log(y)
    sxx = ((lx - lx.mean()) ** 2).sum()
    p = ((lx - lx.mean()) * (ly - ly.mean())).sum() / sxx
    resid = ly - ly.mean() - p * (lx - lx.mean())
    s = np.sqrt((resid**2).sum() / 4)
    half = stats.t.ppf(0.975, 4) * s / np.sqrt(sxx)
    assert fit["exponent"] == pytest.approx(p, rel=1e-12)
    assert fit["exponent_ci"] == pytest.approx((p - half, p + half), rel=1e-10)
    assert fit["prefactor"] == pytest.approx(np.exp(ly.mean() - p * lx.mean()), rel=1e-12)
    assert 0.4 - 0.1 < fit["exponent_ci"][0] < 0.4 < fit["exponent_ci"][1] < 0.4 + 0.1
    # the band on the mean is narrowest, t s / sqrt(n) in log, at the mean of log x
    xm = np.exp(lx.mean())
    lo, hi = fit_band(fit, [xm])
    mid = fit["prefactor"] * xm ** fit["exponent"]
    w = stats.t.ppf(0.975, 4) * s / np.sqrt(6)
    assert (lo[0], hi[0]) == pytest.approx((mid * np.exp(-w), mid * np.exp(w)), rel=1e-10)


def test_confidence_interval_covers_the_true_exponent_at_its_rate():
    # 95 % intervals from noisy data: the true exponent is inside ~95 % of the time
    rng = np.random.default_rng(1)
    x = np.geomspace(1e-4, 1e-2, 7)
    inside = 0
    for _ in range(400):
        y = 3.0 * x**0.4 * np.exp(0.05 * rng.standard_normal(len(x)))
        lo, hi = power_law_fit(x, y)["exponent_ci"]
        inside += lo <= 0.4 <= hi
    assert 0.92 <= inside / 400 <= 0.98


def test_too_few_points_give_no_fit():
    assert power_law_fit([1e-3, 2e-3], [1.0, 2.0]) is None
    assert power_law_fit([1e-3, 2e-3, 3e-3], [1.0, np.nan, 0.0]) is None


def _row(model, t, v, **kw):
    return dict(dict(model=model, sheet_size=60.0, rim_radius=38.0, h_over_R=t,
                     status="done", lifted_regions=1, refinement=None, adaptivity_met=None),
                **{name: v for name in MEASURES}, **kw)


def test_unmet_multi_fold_and_unconverged_points_are_not_fitted():
    x = np.geomspace(1e-4, 1e-2, 5)
    good = [_row("fem", t, 2 * t**0.25, refinement="adaptive", adaptivity_met=True) for t in x]
    bad = [_row("fem", 3e-4, 50.0, refinement="adaptive", adaptivity_met=False),
           _row("fem", 4e-4, 50.0, refinement="adaptive"),  # no ladder record
           _row("fem", 5e-4, 50.0, lifted_regions=2, refinement="adaptive",
                adaptivity_met=True),
           _row("fem", 6e-4, 50.0, status="not_converged", refinement="fixed")]
    fixed = [_row("fem", t, 2 * t**0.25, refinement="fixed") for t in (2e-4, 2e-3)]
    assert [not_fitted_reason(r) for r in bad] == [
        "ladder check not met", "no ladder record", "2 lifted regions", "not converged"]
    assert [not_fitted_reason(r) for r in good + fixed] == [None] * 7
    fits = fit_all(good + bad + fixed)
    for name in MEASURES:  # the exact power law of the fitted points only
        f = fits["fem"][name]
        assert f["n"] == 7 and f["exponent"] == pytest.approx(0.25, abs=1e-12)
        assert fits["lattice"][name] is None
    # the lattice per sheet, over its fitted points
    lat = [_row("lattice", t, 3 * t**0.5) for t in x] + \
        [_row("lattice", t, 3 * t**0.5, sheet_size=120.0) for t in x[:3]] + \
        [_row("lattice", 1e-4, 99.0, sheet_size=120.0, lifted_regions=2)]
    sf = series_fits(lat)
    assert set(sf) == {"lattice R_p=60", "lattice R_p=120"}
    assert sf["lattice R_p=120"]["K_rim_over_K0"]["n"] == 3
    assert fit_all(lat)["lattice"]["core_radius"]["n"] == 8


def test_the_full_point_list():
    pts = scaling_points(FULL)
    fem = [(p, s) for p, s in pts if p["model"] == "fem"]
    lat = [(p, s) for p, s in pts if p["model"] == "lattice"]
    assert [p["h_over_R"] for p, _ in fem] == [1e-2, 5e-3, 3e-3, 2e-3, 1e-3, 5e-4, 3e-4,
                                               2e-4, 1e-4]
    for p, s in fem:  # the plate's adaptive defaults: no mesh overrides
        assert s.fem.refinement == "adaptive" and s.plate_refinement() == "adaptive"
        assert s.fem.mesh_size == "auto" and s.fem.rim_size is None and s.fem.core_size is None
        assert s.fem.continuation == [] and s.fem.symmetry == "mirror" and s.fem.maxiter == 400
        assert s.fem.tolerance == 0.02
        assert s.sheet.thickness == pytest.approx(p["h_over_R"] * 38.0, rel=1e-15)
        assert (s.sheet.size, s.rim.radius, s.push.deflection) == (60.0, 38.0, 0.095)
    series = {}
    for p, s in lat:
        assert (s.sheet.size, s.rim.radius) == (p["sheet_size"], p["rim_radius"])
        assert s.push.deflection == 0.095 and s.sheet.thickness == p["h"]
        assert p["h_over_R"] == pytest.approx(p["h"] / p["rim_radius"], rel=1e-15)
        series.setdefault((p["sheet_size"], p["rim_radius"]), []).append(p["h"])
    assert series == {(60.0, 38.0): [0.2, 0.15, 0.102, 0.07, 0.05, 0.035],
                      (120.0, 76.0): [0.2, 0.1, 0.07, 0.046, 0.023]}
    # the lattice reaches h/R = 3e-4 and overlaps the plate over more than a decade
    lx = [p["h_over_R"] for p, _ in lat]
    assert min(lx) == pytest.approx(3.03e-4, rel=1e-2)
    assert min(max(lx), 1e-2) / max(min(lx), 1e-4) > 10
    # `lattice_h` is the series on the preset's own sheet: the same scenes (hashes)
    old = scaling_points(dict(preset="paper", lattice_h=[0.2, 0.15, 0.102, 0.07, 0.05, 0.035],
                              fem_h_over_R=[]))
    assert [s.model_dump() for _, s in old] == [s.model_dump() for _, s in lat[:6]]


def test_the_quick_and_fixed_point_lists():
    pts = scaling_points(QUICK)
    assert [p["h"] for p, _ in pts if p["model"] == "lattice"] == [0.2, 0.14, 0.1]
    for p, s in pts:
        if p["model"] == "fem":
            rim, core = fem_sizes(p["h"], 13.0, 2.0)
            assert s.fem.refinement == "fixed" and s.fem.mesh_size == 2.0
            assert (s.fem.rim_size, s.fem.core_size) == (rim, core)
            assert s.fem.continuation == [] and s.fem.symmetry == "mirror"
    with pytest.raises(ValueError, match="fem_refinement"):
        scaling_points(dict(QUICK, fem_refinement="graded"))
    # a series given twice is run once
    twice = dict(QUICK, lattice_series=[dict(sheet_size=20, rim_radius=13, h=[0.1, 0.07])])
    assert [p["h"] for p, _ in scaling_points(twice) if p["model"] == "lattice"] == [
        0.2, 0.14, 0.1, 0.07]


def _verdict_rows():
    x = np.geomspace(1e-4, 1e-2, 6)
    rows = [dict(model="lattice", h_over_R=t, K_rim_over_K0=-v, K_rim_band_over_K0=v)
            for t, v in zip(x, 20 * x ** (1 / 3), strict=True)] + \
        [dict(model="fem", h_over_R=x[i], K_rim_over_K0=1.0 + 0.01 * (-1) ** i,
              K_rim_band_over_K0=1.0 + 0.01 * (-1) ** i) for i in range(6)]
    # a non-converged point is neither fitted nor quoted
    rows.append(dict(model="lattice", h_over_R=1e-5, K_rim_over_K0=99.0,
                     K_rim_band_over_K0=99.0, status="not_converged"))
    noisy = 20 * x ** (1 / 3) * np.exp(0.02 * np.sin(np.arange(6)))
    fem = power_law_fit(x, [r["K_rim_over_K0"] for r in rows[6:12]])
    fits = {"lattice": {"K_rim_over_K0": power_law_fit(x, noisy),
                        "K_rim_band_over_K0": power_law_fit(x, noisy)},
            "fem": {"K_rim_over_K0": fem, "K_rim_band_over_K0": fem}}
    return rows, fits


def test_verdict_names_the_supported_claim_on_both_ratios():
    rows, fits = _verdict_rows()
    v = claim_verdict(fits, rows)
    assert set(v) == {"K_rim_over_K0", "K_rim_band_over_K0"}
    assert set(v["K_rim_over_K0"]) == {"lattice", "fem", "models"}
    lat, fem = v["K_rim_over_K0"]["lattice"], v["K_rim_over_K0"]["fem"]
    assert lat.startswith("supports |K_rim|/K0 ∝ (h/R)^(1/3) (Wang 2011) over h/R in "
                          "[0.0001, 0.01]")
    assert fem.startswith("supports |K_rim|/K0 → 1 (Wang & Witten 2009)")
    assert "99" not in lat and "at h/R = 0.01 to" in lat
    assert "thin end h/R in [0.0001, 0.000631]" in lat and "thick end" in lat
    assert v["K_rim_band_over_K0"]["lattice"].startswith(
        "supports |K_rim,band|/K0 ∝ (h/R)^(1/3) (Wang 2011)")
    assert v["K_rim_band_over_K0"]["fem"].startswith("supports |K_rim,band|/K0 → 1")
    # the models' exponents and values disagree: where, on the common range
    m = v["K_rim_over_K0"]["models"]
    assert m.startswith("exponents disagree (lattice exponent 0.3")
    assert "values disagree (95 % bands disjoint) for h/R in [0.0001, 0.01]" in m
    assert claim_verdict({"lattice": {"K_rim_over_K0": None},
                          "fem": {"K_rim_over_K0": None}}, [])["K_rim_over_K0"] == dict(
        lattice="too few fitted points to fit", fem="too few fitted points to fit",
        models="not compared: a model has fewer than three fitted points")


def test_models_agree_where_their_bands_overlap():
    x = np.geomspace(1e-4, 1e-2, 6)
    wiggle = np.exp(0.05 * np.sin(np.arange(6)))
    a = power_law_fit(x, 2 * x**0.3 * wiggle)
    b = power_law_fit(x[2:] * 1.01, 2 * (x[2:] * 1.01) ** 0.3 * wiggle[::-1][2:])
    text = compare_models({"lattice": {"m": a}, "fem": {"m": b}}, "m")
    assert text.startswith("exponents agree") and "values agree within the 95 % bands" in text
    assert "common h/R range [0.000637, 0.01]" in text
    c = power_law_fit(x * 1e3, x**0.3)
    assert compare_models({"lattice": {"m": a}, "fem": {"m": c}}, "m").endswith(
        "the fitted h/R ranges do not overlap")


def _fake_run(d, res):
    d.mkdir(parents=True)
    (d / "result.json").write_text(json.dumps(dict(dict(converged=True), **res)))
    (d / SURFACE).write_text("")
    (d / "config.toml").write_text("")


def _recorded_full_study(runs):
    """Every FULL point given a recorded result (no solve): an exact (h/R)^(1/3) in
    every measure; the plate's ladder met except at h/R = 2e-4."""
    from compare.scene.sweep import point_hash

    pts = scaling_points(FULL)
    for p, s in pts:
        t = p["h_over_R"]
        curv = {name: 3 * t ** (1 / 3) for name in MEASURES}
        res = dict(lifted_regions=1, curvature=curv, counts=dict(vertices=100, dofs=40))
        if p["model"] == "fem":
            met = t != 2e-4
            state = "met" if met else "NOT met"
            res["adaptivity"] = dict(met=met, summary=f"fem.tolerance = 0.02 {state}",
                                     levels=[dict(dofs=50), dict(dofs=900)])
        _fake_run(runs / point_hash(s), res)
    return pts


def test_full_spec_rows_report_and_figure_from_recorded_results(tmp_path):
    # the ladder fields are read, the unmet point is marked and not fitted, the
    # outputs carry the new fields
    runs = tmp_path / "runs"
    pts = _recorded_full_study(runs)
    rows = collect(pts, runs)
    fem = {r["h_over_R"]: r for r in rows if r["model"] == "fem"}
    assert fem[2e-4]["adaptivity_met"] is False and not fem[2e-4]["fitted"]
    assert fem[2e-4]["not_fitted"] == "ladder check not met"
    assert fem[1e-3]["adaptivity_levels"] == 2 and fem[1e-3]["final_dofs"] == 900
    assert fem[1e-3]["adaptivity_summary"] == "fem.tolerance = 0.02 met"
    assert {(r["sheet_size"], r["rim_radius"]) for r in rows if r["model"] == "lattice"} == {
        (60.0, 38.0), (120.0, 76.0)}
    fits = fit_all(rows)
    assert fits["fem"]["K_rim_band_over_K0"]["n"] == 8
    assert fits["lattice"]["core_radius_over_R"]["n"] == 11
    summary = dict(spec=FULL, rows=rows, fits=fits, series_fits=series_fits(rows),
                   verdict=claim_verdict(fits, rows),
                   agreement={n: compare_models(fits, n) for n in MEASURES})
    # an exact (h/R)^(1/3) on both: its zero-width interval still holds 1/3
    assert summary["verdict"]["K_rim_band_over_K0"]["fem"].startswith(
        "supports |K_rim,band|/K0 ∝ (h/R)^(1/3) (Wang 2011) over h/R in [0.0001, 0.01]")
    assert summary["agreement"]["core_radius"].startswith("exponents agree")
    assert "values agree within the 95 % bands" in summary["agreement"]["core_radius"]
    write_scaling(tmp_path, summary)
    report = (tmp_path / "report.md").read_text()
    assert "- fem R_p = 60, h/R = 0.0002: ladder check not met (fem.tolerance = 0.02 NOT " \
           "met)" in report
    assert "R_p = 120, R = 76: h = 0.2, 0.1, 0.07, 0.046, 0.023" in report
    assert "adaptive refinement at the plate's defaults" in report
    assert "### |K_rim,band| / K0 (band ∝ √(hR))" in report and "lattice R_p=120" in report
    with open(tmp_path / "scaling.csv") as fh:
        cols = next(csv.reader(fh))
    assert set(cols) >= {"sheet_size", "rim_radius", "h", "adaptivity_met", "adaptivity_summary",
                         "adaptivity_levels", "final_dofs", "fitted", "not_fitted", *MEASURES}
    # a labelled panel per measure and one of the unknowns; sheets and unfitted marked
    fig = scaling_figure(summary)
    axes = fig.get_axes()
    assert len(axes) == len(MEASURES) + 1 >= 8
    assert [a.get_title()[:3] for a in axes] == [f"({c})" for c in "abcdefghi"]
    assert all(a.get_xlabel() == "h / R" and a.get_ylabel() for a in axes)
    legend = [t.get_text() for t in axes[1].get_legend().get_texts()]
    assert {"lattice R_p = 60", "lattice R_p = 120", "fem", "fem, not fitted"} <= set(legend)


def test_a_measure_a_stored_result_predates_is_read_from_its_surface(tmp_path):
    # a run recorded before locality_sector_interior: collect computes it from the
    # run's surface.vtu (no solve), as dcone_measures would; a recorded value is kept
    import lattice
    from compare.measures.curvature import angle_deficit
    from compare.measures.dcone import sector_band_interior
    from compare.scene.output import write_surface
    from compare.scene.sweep import point_hash

    pts = scaling_points(dict(preset="paper", lattice_h=[0.1, 0.05], fem_h_over_R=[]))
    lat = lattice.hexagon(60)
    r = np.hypot(lat.points[:, 0], lat.points[:, 1])
    bump = 0.3 * np.exp(-((lat.points[:, 0] + 33.0) ** 2 + lat.points[:, 1] ** 2) / 9.0)
    x = np.column_stack([lat.points[:, :2], r**2 / 160.0 + bump])
    for (_, scene), recorded in zip(pts, (None, 0.5), strict=True):
        curv = dict.fromkeys(MEASURES, 1.0)
        if recorded is None:
            del curv["locality_sector_interior"]
        else:
            curv["locality_sector_interior"] = recorded
        d = tmp_path / point_hash(scene)
        _fake_run(d, dict(lifted_regions=1, buckled_axis_deg=12.0, curvature=curv))
        write_surface(d / SURFACE, x, lat.triangles, dict(reference=lat.points))
    rows = collect(pts, tmp_path)
    want = sector_band_interior(angle_deficit(lat.points, x, lat.triangles), lat.points,
                                lat.triangles, 38.0, 12.0)["locality"]
    assert 0.05 < want < 0.95  # the bump's K of both signs and the bowl's K > 0
    assert rows[0]["locality_sector_interior"] == pytest.approx(want, rel=1e-12)
    assert rows[1]["locality_sector_interior"] == 0.5
    assert rows[0]["locality_sector"] == 1.0


def test_the_command_prints_both_verdicts_and_the_unmet_ladders(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    import compare.studies.scaling as scaling
    from compare.cli import app

    real = scaling.run_scaling

    class NoSolve:  # every point is recorded: nothing may be submitted
        def submit(self, *args):
            raise AssertionError("a FULL point was submitted")

    def recorded(out, ex, quick=False, progress=None, spec=None):
        _recorded_full_study(out / "runs")
        return real(out, NoSolve(), quick, progress, spec)

    monkeypatch.setattr(scaling, "run_scaling", recorded)
    res = CliRunner().invoke(app, ["scaling", "--out", str(tmp_path / "s"), "--no-progress"])
    assert res.exit_code == 0, res.output
    assert "K_rim_over_K0, lattice: supports |K_rim|/K0 ∝ (h/R)^(1/3)" in res.output
    assert "K_rim_band_over_K0, lattice vs fem: exponents agree" in res.output
    assert "20 points, 0 not done, 1 ladder check not met" in res.output


def test_small_study_end_to_end(tmp_path):
    spec = dict(preset="small", set=["sheet.size=10", "rim.radius=6.5",
                                     "push.deflection=0.15"],
                lattice_h=[0.2, 0.14, 0.1],
                lattice_series=[dict(sheet_size=12, rim_radius=7.8, h=[0.14])],
                fem_h_over_R=[3e-2, 2e-2, 1.5e-2], fem_refinement="fixed",
                fem_mesh=3.0, fem_continuation=[])
    with ThreadPoolExecutor(1) as ex:
        s = run_scaling(tmp_path, ex, spec=spec)
    assert {p.name for p in tmp_path.iterdir()} >= {"runs", "scaling.json", "scaling.csv",
                                                   "scaling.png", "report.md"}
    doc = json.loads((tmp_path / "scaling.json").read_text())
    assert len(doc["rows"]) == 7 and set(doc["verdict"]) == {"K_rim_over_K0",
                                                             "K_rim_band_over_K0"}
    assert set(doc["agreement"]) == set(MEASURES)
    assert set(doc["series_fits"]) == {"lattice R_p=10", "lattice R_p=12"}
    assert {r["sheet_size"] for r in doc["rows"] if r["model"] == "lattice"} == {10.0, 12.0}
    report = (tmp_path / "report.md").read_text()
    assert "## Which claim about K_rim/K0" in report and "## Where the models disagree" in report
    for r in s["rows"]:
        if r["model"] == "fem" and r["status"] == "done":  # fixed meshes: no ladder
            assert r["refinement"] == "fixed" and r["adaptivity_met"] is None
            assert r["final_dofs"] > 0
        assert r["K_rim_band_over_K0"] is not None or r["status"] != "done"
    # the fits use exactly the fitted (converged one-fold) points of each model
    for model in ("lattice", "fem"):
        good = [r for r in s["rows"] if r["model"] == model and r["status"] == "done"
                and r["lifted_regions"] == 1]
        assert good == [r for r in s["rows"] if r["model"] == model and r["fitted"]]
        fit = s["fits"][model]["K_rim_over_K0"]
        assert (fit is None) == (len(good) < 3)
        if fit is not None:
            assert fit["n"] == len(good)
    # a re-run reuses every finished point
    before = {p: p.stat().st_mtime for p in (tmp_path / "runs").glob("*/result.json")}
    with ThreadPoolExecutor(1) as ex:
        run_scaling(tmp_path, ex, spec=spec)
    assert {p: p.stat().st_mtime for p in (tmp_path / "runs").glob("*/result.json")} == before
