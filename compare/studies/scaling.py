"""``dcone scaling``: both models over the thickness, with power-law fits.

The lattice runs over h where it is valid (h < a, ε ≤ 0.25) on one or more
sheets (series of ``sheet.size``, ``rim.radius`` and h at the preset's ε: the
paper's R_p = 60 and a sheet twice its size, so that its h/R reaches 3e-4), the
FEM plate over h/R from 1e-2 to 1e-4 (mirror half sheet; by default adaptive
refinement at the plate's own defaults, each point checked against its own
ladder, or fixed meshes with rim and core element sizes following the
boundary-layer widths sqrt(h R) and h^(1/3) R^(2/3)). Every point is a run
directory of the sweep machinery (hashed, atomic, reused, failures recorded);
the fits are y = A (h/R)^p by least squares in log-log with a Student-t
confidence interval on p, over the converged one-fold points (on the adaptive
plate: only those whose ladder met ``fem.tolerance``), for

- |K_rim| / K0 at the nearest vertex and averaged over the rim band of width
  ∝ sqrt(h R) (the two published claims: → 1, Wang & Witten 2009;
  ∝ (h/R)^{1/3}, Wang 2011),
- the width of the negative-K band at the rim, and over sqrt(h R),
- the core radius |z_fit(0) − z(0)| / |slope| (expected ∝ h^{1/3} R^{2/3}), and
  over R,
- the locality ratio |∫_band K| / ∫_band |K| over the sector band, and over
  the sector band inside the sheet (stopped at 0.9 of the edge distance, clear
  of the free edge's layer of K; recomputed from a run's surface.vtu when its
  result.json predates it, :func:`surface_measures`).

The core computes and fits; :func:`write_scaling` writes ``scaling.json``,
``scaling.csv``, ``scaling.png`` and ``report.md``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from compare.scene.config import load_scene
from compare.scene.output import SURFACE
from compare.scene.report import get_path
from compare.scene.sweep import point_hash, point_status

MEASURES = {
    "K_rim_over_K0": ("curvature", "K_rim_over_K0"),
    "K_rim_band_over_K0": ("curvature", "K_rim_band_over_K0"),
    "negative_band_width": ("curvature", "negative_band_width"),
    "negative_band_width_over_sqrt_hR": ("curvature", "negative_band_width_over_sqrt_hR"),
    "core_radius": ("curvature", "core_radius"),
    "core_radius_over_R": ("curvature", "core_radius_over_R"),
    "locality_sector": ("curvature", "locality_sector"),
    "locality_sector_interior": ("curvature", "locality_sector_interior"),
}
LABELS = {
    "K_rim_over_K0": "|K_rim| / K0 (nearest vertex)",
    "K_rim_band_over_K0": "|K_rim,band| / K0 (band ∝ √(hR))",
    "negative_band_width": "negative band width (a)",
    "negative_band_width_over_sqrt_hR": "negative band width / √(hR)",
    "core_radius": "core radius (a)",
    "core_radius_over_R": "core radius / R",
    "locality_sector": "|∫K| / ∫|K| (sector band)",
    "locality_sector_interior": "|∫K| / ∫|K| (sector band inside the sheet)",
}
#: the measures :func:`collect` recomputes from a run's surface.vtu when its
#: result.json predates them (:func:`surface_measures`)
SURFACE_MEASURES = ("locality_sector_interior",)
#: the measures the verdict on the two published claims is given for
CLAIM_MEASURES = ("K_rim_over_K0", "K_rim_band_over_K0")
MODELS = ("lattice", "fem")
#: round-off allowance of the interval tests (an exact power law has a zero-width interval)
ROUND_OFF = 1e-9

FULL = dict(
    preset="paper",
    # (sheet.size, rim.radius, h) at the preset's epsilon = 0.095: the paper's
    # sheet, and one twice as large reaching h/R = 3e-4
    lattice_series=[
        dict(sheet_size=60.0, rim_radius=38.0, h=[0.2, 0.15, 0.102, 0.07, 0.05, 0.035]),
        dict(sheet_size=120.0, rim_radius=76.0, h=[0.2, 0.1, 0.07, 0.046, 0.023]),
    ],
    fem_h_over_R=[1e-2, 5e-3, 3e-3, 2e-3, 1e-3, 5e-4, 3e-4, 2e-4, 1e-4],
    fem_refinement="adaptive", fem_maxiter=400,
)
QUICK = dict(
    preset="small",
    lattice_h=[0.2, 0.14, 0.1],
    fem_h_over_R=[1e-2, 5e-3, 2.5e-3],
    fem_refinement="fixed", fem_mesh=2.0, fem_continuation=[],
)


def fem_sizes(h: float, R: float, mesh: float) -> tuple[float, float]:
    """Rim and core element sizes of a fixed mesh for thickness h.

    Parameters
    ----------
    h, R : float
        Thickness and rim radius (a).
    mesh : float
        The bulk element size (a).

    Returns
    -------
    rim, core : float
        A third of the boundary-layer width sqrt(h R) at the rim and of the
        core h^(1/3) R^(2/3), each at most mesh / 3.
    """
    rim = min(mesh / 3, math.sqrt(h * R) / 3)
    core = min(mesh / 3, h ** (1 / 3) * R ** (2 / 3) / 3)
    return rim, core


def lattice_series(spec: dict, base) -> list[dict]:
    """The spec's lattice series, each ``sheet_size``, ``rim_radius`` and ``h``.

    Parameters
    ----------
    spec : dict
        ``lattice_h`` (a series on ``base``'s own sheet and rim, the paper
        sheet in the ``paper`` preset) and/or ``lattice_series`` (dicts with
        ``sheet_size``, ``rim_radius``, ``h``).
    base : compare.scene.config.Scene
        The preset with the spec's common overrides.

    Returns
    -------
    list of dict
        ``lattice_h``'s series first, then ``lattice_series`` in order.
    """
    out = []
    if spec.get("lattice_h"):
        out.append(dict(sheet_size=float(base.sheet.size), rim_radius=float(base.rim.radius),
                        h=list(spec["lattice_h"])))
    for s in spec.get("lattice_series", []):
        out.append(dict(sheet_size=float(s["sheet_size"]), rim_radius=float(s["rim_radius"]),
                        h=list(s["h"])))
    return out


def fem_refinement(spec: dict) -> str:
    """The spec's ``fem_refinement``: ``adaptive`` or ``fixed`` (absent: fixed when
    the spec gives ``fem_mesh``, else adaptive)."""
    ref = spec.get("fem_refinement", "fixed" if "fem_mesh" in spec else "adaptive")
    if ref not in ("adaptive", "fixed"):
        raise ValueError(f"fem_refinement = {ref!r} must be 'adaptive' or 'fixed'")
    return ref


def fem_overrides(spec: dict, h: float, R: float) -> list[str]:
    """The scene overrides of one FEM point of thickness ``h`` (a).

    Adaptive: ``fem.refinement = 'adaptive'`` at the plate's adaptive defaults
    (no mesh, rim, core size or continuation set). Fixed: ``fem.mesh_size =
    fem_mesh``, rim and core sizes from :func:`fem_sizes`, ``fem.continuation =
    fem_continuation``. Both: the mirror half sheet and ``fem_maxiter`` if given.
    """
    out = [f"sheet.thickness={h!r}", "fem.symmetry='mirror'"]
    if "fem_maxiter" in spec:
        out.append(f"fem.maxiter={int(spec['fem_maxiter'])}")
    if fem_refinement(spec) == "adaptive":
        return out + ["fem.refinement='adaptive'"]
    rim, core = fem_sizes(h, R, spec["fem_mesh"])
    cont = ",".join(repr(c) for c in spec.get("fem_continuation", []))
    return out + [f"fem.mesh_size={spec['fem_mesh']!r}", f"fem.rim_size={rim!r}",
                  f"fem.core_size={core!r}", f"fem.continuation=[{cont}]",
                  "fem.refinement='fixed'"]


def scaling_points(spec: dict) -> list:
    """(params, Scene) for every lattice and FEM point of the study.

    Parameters
    ----------
    spec : dict
        ``preset``; the lattice series (:func:`lattice_series`);
        ``fem_h_over_R`` (on the preset's sheet); ``fem_refinement``
        (:func:`fem_refinement`), with ``fem_mesh`` and ``fem_continuation``
        when fixed; optionally ``fem_maxiter`` and ``set`` (overrides for
        every point).

    Returns
    -------
    list of (dict, Scene)
        params ``model``, ``sheet_size``, ``rim_radius``, ``h``, ``h_over_R``; a
        point given twice (the same scene) is listed once.
    """
    common = list(spec.get("set", []))
    base = load_scene(preset=spec["preset"], overrides=common)
    points = []
    for s in lattice_series(spec, base):
        geom = [f"sheet.size={s['sheet_size']!r}", f"rim.radius={s['rim_radius']!r}"]
        for h in s["h"]:
            sc = load_scene(preset=spec["preset"], model="lattice",
                            overrides=common + geom + [f"sheet.thickness={h!r}"])
            points.append((dict(model="lattice", sheet_size=s["sheet_size"],
                                rim_radius=s["rim_radius"], h=h, h_over_R=h / s["rim_radius"]),
                           sc))
    R, size = float(base.rim.radius), float(base.sheet.size)
    for t in spec["fem_h_over_R"]:
        sc = load_scene(preset=spec["preset"], model="fem",
                        overrides=common + fem_overrides(spec, t * R, R))
        points.append((dict(model="fem", sheet_size=size, rim_radius=R, h=t * R, h_over_R=t),
                       sc))
    seen, unique = set(), []
    for p in points:
        if point_hash(p[1]) not in seen:
            seen.add(point_hash(p[1]))
            unique.append(p)
    return unique


def power_law_fit(x, y, confidence: float = 0.95) -> dict | None:
    """Fit |y| = A x^p by least squares on (log x, log |y|).

    Parameters
    ----------
    x, y : array_like
        The points; non-finite, zero and negative x and zero or non-finite y
        are left out.
    confidence : float
        The two-sided level of the interval on p.

    Returns
    -------
    dict or None
        ``exponent`` p, ``exponent_ci`` (lo, hi) at ``confidence`` (Student t,
        n − 2 degrees of freedom), ``prefactor`` A, ``n``, ``x_range``,
        ``confidence`` and, for :func:`fit_band`, ``log_x_mean``, ``sxx`` (the
        sum of squared deviations of log x), ``residual_std`` (of log |y|) and
        ``t``; None with fewer than three finite positive points.
    """
    from scipy import stats

    x = np.asarray(x, dtype=float)
    y = np.abs(np.asarray(y, dtype=float))
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    n = int(ok.sum())
    if n < 3:
        return None
    lx, ly = np.log(x[ok]), np.log(y[ok])
    fit = stats.linregress(lx, ly)
    t = float(stats.t.ppf(0.5 + confidence / 2, n - 2))
    half = float(t * fit.stderr)
    resid = ly - (fit.intercept + fit.slope * lx)
    return dict(exponent=float(fit.slope), exponent_ci=(float(fit.slope - half),
                                                         float(fit.slope + half)),
                prefactor=float(math.exp(fit.intercept)), n=n,
                x_range=(float(x[ok].min()), float(x[ok].max())), confidence=confidence,
                log_x_mean=float(lx.mean()), sxx=float(((lx - lx.mean()) ** 2).sum()),
                residual_std=float(np.sqrt((resid ** 2).sum() / (n - 2))), t=t)


def fit_band(fit: dict, x) -> tuple[np.ndarray, np.ndarray]:
    """The ``fit``'s confidence band on the mean of |y| at ``x``.

    Parameters
    ----------
    fit : dict
        A :func:`power_law_fit` result.
    x : array_like
        Where (h/R).

    Returns
    -------
    lo, hi : ndarray
        A x^p exp(∓ t s sqrt(1/n + (log x − mean)^2 / Sxx)), s the residual
        standard deviation of log |y|.
    """
    lx = np.log(np.asarray(x, dtype=float))
    mid = fit["prefactor"] * np.exp(fit["exponent"] * lx)
    half = fit["t"] * fit["residual_std"] * np.sqrt(
        1 / fit["n"] + (lx - fit["log_x_mean"]) ** 2 / fit["sxx"])
    return mid * np.exp(-half), mid * np.exp(half)


def not_fitted_reason(row: dict) -> str | None:
    """Why a row is left out of the fits, or None if it is fitted.

    Fitted: finished and converged (``status`` done), one lifted region, and on
    an adaptive plate a ladder that met its ``fem.tolerance``
    (``adaptivity_met``); a fixed-mesh plate has no ladder to meet. A missing
    ``status`` or ``lifted_regions`` key counts as done, one region.
    """
    status = row.get("status", "done")
    if status != "done":
        return status.replace("_", " ")
    lifted = row.get("lifted_regions", 1)
    if lifted != 1:
        return f"{lifted} lifted regions"
    if row.get("refinement") == "adaptive" and row.get("adaptivity_met") is not True:
        return "no ladder record" if row.get("adaptivity_met") is None else \
            "ladder check not met"
    return None


def _fitted(rows: list[dict], model: str, name: str | None = None) -> list[dict]:
    """The fitted rows of ``model`` (with a finite ``name`` if given), by h/R."""
    sel = [r for r in rows if r["model"] == model and not_fitted_reason(r) is None]
    if name is not None:
        sel = [r for r in sel if r.get(name) is not None and np.isfinite(r[name])]
    return sorted(sel, key=lambda r: r["h_over_R"])


def _fit_measures(rows: list[dict]) -> dict:
    """:func:`power_law_fit` of every measure over ``rows`` (already selected)."""
    x = [r["h_over_R"] for r in rows]
    return {name: power_law_fit(x, [np.nan if r.get(name) is None else r[name]
                                    for r in rows]) for name in MEASURES}


def fit_all(rows: list[dict]) -> dict:
    """Power-law fits per model and measure over the fitted points
    (:func:`not_fitted_reason`); the lattice's over all its sheets together."""
    return {model: _fit_measures(_fitted(rows, model)) for model in MODELS}


def series_fits(rows: list[dict]) -> dict:
    """The lattice's fits per sheet (key ``lattice R_p=<size>``), over its fitted points."""
    sizes = sorted({r["sheet_size"] for r in rows if r["model"] == "lattice"})
    return {f"lattice R_p={s:g}": _fit_measures([r for r in _fitted(rows, "lattice")
                                                  if r["sheet_size"] == s]) for s in sizes}


def _claim(fit: dict, values) -> str:
    """``third`` (interval holds 1/3, not 0), ``one`` (holds 0, the ratio comes
    below 1.5) or ``neither``."""
    lo, hi = _widened(fit["exponent_ci"])
    third, flat = lo <= 1 / 3 <= hi, lo <= 0 <= hi
    if third and not flat:
        return "third"
    if flat and min(values) < 1.5:
        return "one"
    return "neither"


def _widened(ci) -> tuple[float, float]:
    """An interval widened by :data:`ROUND_OFF`."""
    return ci[0] - ROUND_OFF, ci[1] + ROUND_OFF


def _fit_text(fit: dict) -> str:
    lo, hi = fit["exponent_ci"]
    return f"exponent {fit['exponent']:.3f} [{lo:.3f}, {hi:.3f}]"


def _range_text(fit: dict) -> str:
    return f"h/R in [{fit['x_range'][0]:.3g}, {fit['x_range'][1]:.3g}]"


def _ends(used: list[dict], name: str) -> str:
    """The claim at the thin and the thick end: fits over the thinner and the
    thicker ceil(n/2) points (n >= 5), or '' with fewer."""
    k = math.ceil(len(used) / 2)
    if len(used) < 5:
        return ""
    short = dict(third="∝ (h/R)^(1/3)", one="→ 1", neither="neither claim")
    parts = []
    for end, sub in (("thin end", used[:k]), ("thick end", used[-k:])):
        fit = power_law_fit([r["h_over_R"] for r in sub], [r[name] for r in sub])
        if fit is None:  # zeros among the values: fewer than three to fit
            continue
        claim = _claim(fit, [abs(r[name]) for r in sub])
        parts.append(f"{end} {_range_text(fit)}: {_fit_text(fit)} ({short[claim]})")
    return "".join("; " + p for p in parts)


def _model_verdict(fit: dict | None, used: list[dict], name: str) -> str:
    """One model's verdict on the two claims for the ratio ``name``."""
    if fit is None:
        return "too few fitted points to fit"
    sym = "|K_rim|/K0" if name == "K_rim_over_K0" else "|K_rim,band|/K0"
    span = (f"{sym} = {abs(used[-1][name]):.3g} at h/R = {used[-1]['h_over_R']:.3g} to "
            f"{abs(used[0][name]):.3g} at {used[0]['h_over_R']:.3g}")
    rng, ft = _range_text(fit), _fit_text(fit)
    lo, hi = _widened(fit["exponent_ci"])
    claim = _claim(fit, [abs(r[name]) for r in used])
    if claim == "third":
        text = f"supports {sym} ∝ (h/R)^(1/3) (Wang 2011) over {rng}: {ft} ({span})"
    elif claim == "one":
        text = f"supports {sym} → 1 (Wang & Witten 2009) over {rng}: {ft} includes 0 ({span})"
    else:
        text = (f"neither claim: {ft} over {rng} (1/3 "
                f"{'inside' if lo <= 1 / 3 <= hi else 'outside'}, 0 "
                f"{'inside' if lo <= 0 <= hi else 'outside'} the interval; {span})")
    return text + _ends(used, name)


def compare_models(fits: dict, name: str) -> str:
    """Where the lattice's and the plate's fits of ``name`` disagree.

    The exponents disagree when their intervals are disjoint; the values where
    the 95 % bands of the mean (:func:`fit_band`) are disjoint, looked for on
    the h/R range both fits cover.
    """
    a, b = fits.get("lattice", {}).get(name), fits.get("fem", {}).get(name)
    if a is None or b is None:
        return "not compared: a model has fewer than three fitted points"
    (alo, ahi), (blo, bhi) = _widened(a["exponent_ci"]), _widened(b["exponent_ci"])
    apart = ahi < blo or bhi < alo
    text = (f"exponents {'disagree' if apart else 'agree'} (lattice {_fit_text(a)}, "
            f"fem {_fit_text(b)})")
    lo, hi = max(a["x_range"][0], b["x_range"][0]), min(a["x_range"][1], b["x_range"][1])
    if lo > hi:
        return text + "; the fitted h/R ranges do not overlap"
    xs = np.geomspace(lo, hi, 41)
    (la, ha), (lb, hb) = fit_band(a, xs), fit_band(b, xs)
    off = (ha * (1 + ROUND_OFF) < lb) | (hb * (1 + ROUND_OFF) < la)
    mid = math.sqrt(lo * hi)
    ratio = (b["prefactor"] * mid ** b["exponent"]) / (a["prefactor"] * mid ** a["exponent"])
    where = (f"values disagree (95 % bands disjoint) for h/R in [{xs[off].min():.3g}, "
             f"{xs[off].max():.3g}]" if off.any() else "values agree within the 95 % bands")
    return (f"{text}; on the common h/R range [{lo:.3g}, {hi:.3g}] {where}; "
            f"fem / lattice = {ratio:.3g} at h/R = {mid:.3g}")


def claim_verdict(fits: dict, rows: list) -> dict:
    """Which claim about the rim's curvature ratio the data support.

    Returns
    -------
    dict
        Per ratio of :data:`CLAIM_MEASURES` (those in ``fits``), per model: a
        sentence naming the supported claim, its exponent and interval, the
        h/R range and the ratio's span, and the claim at the thin and thick
        end; under ``models``: :func:`compare_models`. Only fitted rows
        (:func:`not_fitted_reason`) are quoted.
    """
    out = {}
    for name in CLAIM_MEASURES:
        if not any(name in f for f in fits.values()):
            continue
        v = {model: _model_verdict(f.get(name), _fitted(rows, model, name), name)
             for model, f in fits.items()}
        v["models"] = compare_models(fits, name)
        out[name] = v
    return out


def _result_fields(res: dict) -> dict:
    """A row's fields read from one point's result.json."""
    out = dict(message=res.get("message"), lifted_regions=res.get("lifted_regions"),
               wall_seconds=res.get("wall_seconds"),
               vertices=get_path(res, ("counts", "vertices")),
               final_dofs=get_path(res, ("counts", "dofs")))
    for name, path in MEASURES.items():
        v = get_path(res, path)
        out[name] = None if v is None else float(v)
    adapt = res.get("adaptivity")
    if adapt:
        levels = adapt.get("levels") or []
        out.update(adaptivity_met=bool(adapt.get("met")), adaptivity_summary=adapt.get("summary"),
                   adaptivity_levels=len(levels))
        if levels:
            out["final_dofs"] = levels[-1]["dofs"]
    return out


def surface_measures(directory: Path, res: dict, R: float) -> dict:
    """The measures of :data:`SURFACE_MEASURES` from a finished run's stored surface.

    No solve: the angle deficits of ``surface.vtu`` (deformed points, triangles,
    point data ``reference``), the buckled axis of ``result.json`` and
    :func:`compare.measures.dcone.sector_band_interior`, the rule
    :func:`compare.measures.dcone.dcone_measures` applies to a new run.

    Parameters
    ----------
    directory : Path
        The run directory (``surface.vtu``).
    res : dict
        Its ``result.json`` (``buckled_axis_deg``; None counts as 0).
    R : float
        The rim radius (a).

    Returns
    -------
    dict
        ``locality_sector_interior``.
    """
    import meshio

    from compare.measures.curvature import angle_deficit
    from compare.measures.dcone import sector_band_interior

    m = meshio.read(Path(directory) / SURFACE)
    ref, x, tri = m.point_data["reference"], m.points, m.cells_dict["triangle"]
    band = sector_band_interior(angle_deficit(ref, x, tri), ref, tri, R,
                                res.get("buckled_axis_deg") or 0.0)
    return dict(locality_sector_interior=float(band["locality"]))


def _read_point(d: Path, R: float) -> dict:
    """A row's fields from the run directory ``d`` (:func:`_result_fields`), the
    :data:`SURFACE_MEASURES` its result.json lacks recomputed from its surface."""
    res = json.loads((d / "result.json").read_text())
    out = _result_fields(res)
    if any(out[k] is None for k in SURFACE_MEASURES) and (d / SURFACE).exists():
        again = surface_measures(d, res, R)
        out.update({k: again[k] for k in SURFACE_MEASURES if out[k] is None})
    return out


def collect(points: list, runs: Path) -> list[dict]:
    """One row per point: the params, hash, status, the plate's refinement, the
    result's measures and ladder (``adaptivity_met``, ``adaptivity_summary``,
    ``adaptivity_levels``, ``final_dofs``), ``fitted`` and ``not_fitted`` (the
    reason, :func:`not_fitted_reason`). A measure of :data:`SURFACE_MEASURES`
    that a stored result.json predates is recomputed from its surface.vtu
    (:func:`surface_measures`): refitting a finished study needs no solve."""
    rows = []
    for params, scene in points:
        d = runs / point_hash(scene)
        row = dict(params, hash=d.name, status=point_status(runs, d.name),
                   refinement=scene.plate_refinement() if params["model"] == "fem" else None,
                   message=None, lifted_regions=None, wall_seconds=None, vertices=None,
                   final_dofs=None, adaptivity_met=None, adaptivity_levels=None,
                   adaptivity_summary=None, **dict.fromkeys(MEASURES))
        res_path = d / "result.json"
        if res_path.exists():
            row.update(_read_point(d, float(params["rim_radius"])))
        elif row["status"] == "failed":
            row["message"] = json.loads(d.with_name(d.name + ".failed.json").read_text())[
                "error"]
        reason = not_fitted_reason(row)
        row.update(fitted=reason is None, not_fitted=reason)
        rows.append(row)
    return rows


def run_scaling(out: Path, executor, quick: bool = False, progress=None,
                spec: dict | None = None) -> dict:
    """Run (or reuse) every point under ``OUT/runs``, fit, and write the outputs.

    Parameters
    ----------
    out : Path
        The study directory.
    executor : concurrent.futures.Executor
        Where the points run.
    quick : bool
        :data:`QUICK` in place of :data:`FULL`.
    progress : callable, optional
        Called with each point's status.
    spec : dict, optional
        Replaces :data:`FULL` / :data:`QUICK` (tests, custom studies).

    Returns
    -------
    dict
        ``spec``, ``rows``, ``fits``, ``series_fits``, ``verdict``
        (:func:`claim_verdict`) and ``agreement`` (:func:`compare_models` per
        measure).
    """
    from compare.scene.sweep import run_sweep

    if spec is None:
        spec = QUICK if quick else FULL
    points = scaling_points(spec)
    # the costliest first (the thinnest FEM sheets, then the thinnest lattices,
    # larger sheets first): the pool is not left waiting on one long point at the end
    order = sorted(points, key=lambda p: (p[0]["model"] != "fem", p[0]["h_over_R"],
                                          -p[0]["sheet_size"]))
    sweep = dict(base=spec["preset"], set={}, grid={},
                 keys=["model", "sheet_size", "h_over_R"], points=order)
    runs = Path(out) / "runs"
    run_sweep(sweep, runs, executor, progress)
    rows = collect(points, runs)
    fits = fit_all(rows)
    summary = dict(spec=spec, rows=rows, fits=fits, series_fits=series_fits(rows),
                   verdict=claim_verdict(fits, rows),
                   agreement={name: compare_models(fits, name) for name in MEASURES})
    write_scaling(Path(out), summary)
    return summary


def write_scaling(out: Path, summary: dict) -> None:
    """scaling.json, scaling.csv, scaling.png and report.md (each written atomically)."""
    from compare.scene.output import atomic_write_csv, atomic_write_text

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "scaling.json", json.dumps(summary, indent=2, default=str) + "\n")
    atomic_write_csv(out / "scaling.csv", summary["rows"])
    _plot(out / "scaling.png", summary)
    atomic_write_text(out / "report.md", _report(summary))


def _series(rows: list[dict]) -> list[tuple]:
    """(label, marker, colour, model, rows) per lattice sheet, then the plate."""
    sizes = sorted({r["sheet_size"] for r in rows if r["model"] == "lattice"})
    out = [(f"lattice R_p = {s:g}", "o^Dv"[i % 4], "C0", "lattice",
            [r for r in rows if r["model"] == "lattice" and r["sheet_size"] == s])
           for i, s in enumerate(sizes)]
    return out + [("fem", "s", "C1", "fem", [r for r in rows if r["model"] == "fem"])]


def _panel(ax, name: str, summary: dict, letter: str) -> None:
    """One measure against h/R: every point with a value (open: not fitted), each
    model's fit with its 95 % band and exponent interval."""
    for label, marker, colour, _, rows in _series(summary["rows"]):
        sel = [r for r in rows if r.get(name) is not None and np.isfinite(r[name])
               and r[name] != 0]
        for fitted, suffix, face in ((True, "", colour), (False, ", not fitted", "none")):
            part = [r for r in sel if bool(r.get("fitted")) == fitted]
            if part:
                ax.loglog([r["h_over_R"] for r in part], [abs(r[name]) for r in part],
                          marker, color=colour, mfc=face, ls="none", label=label + suffix)
    for model, colour in (("lattice", "C0"), ("fem", "C1")):
        fit = summary["fits"][model].get(name)
        if fit:
            xs = np.geomspace(*fit["x_range"], 50)
            lo, hi = fit["exponent_ci"]
            ax.loglog(xs, fit["prefactor"] * xs ** fit["exponent"], "-", color=colour,
                      label=f"{model} fit: p = {fit['exponent']:.2f} [{lo:.2f}, {hi:.2f}]")
            ax.fill_between(xs, *fit_band(fit, xs), color=colour, alpha=0.15, lw=0)
    if name in CLAIM_MEASURES:
        ax.axhline(1.0, color="grey", ls=":", label="→ 1 (2009)")
        _third_guide(ax, [r for *_, rows in _series(summary["rows"]) for r in rows], name)
    ax.set_title(f"({letter}) {LABELS[name]}", fontsize=9)
    ax.set_xlabel("h / R")
    ax.set_ylabel(LABELS[name])
    ax.legend(fontsize=6)


def _third_guide(ax, rows: list[dict], name: str) -> None:
    """A dashed (h/R)^(1/3) line through the geometric mean of the plotted points."""
    pts = [(r["h_over_R"], abs(r[name])) for r in rows
           if r.get(name) is not None and np.isfinite(r[name]) and r[name] != 0]
    if len(pts) < 2:
        return
    x, y = np.array(pts).T
    xs = np.geomspace(x.min(), x.max(), 20)
    y0 = np.exp(np.log(y).mean() - np.log(x).mean() / 3)
    ax.loglog(xs, y0 * xs ** (1 / 3), "--", color="grey", lw=0.8, label="∝ (h/R)^(1/3) (2011)")


def _dofs_panel(ax, rows: list[dict], letter: str) -> None:
    """The unknowns per point: the plate's final level (open: ladder not met),
    the lattice's 3 per vertex."""
    for label, marker, colour, model, sel in _series(rows):
        if model == "lattice":
            pts = [(r["h_over_R"], 3 * r["vertices"], True) for r in sel if r.get("vertices")]
        else:
            pts = [(r["h_over_R"], r["final_dofs"], r.get("adaptivity_met") is not False)
                   for r in sel if r.get("final_dofs")]
        for ok, suffix, face in ((True, "", colour), (False, ", ladder not met", "none")):
            part = [p for p in pts if p[2] == ok]
            if part:
                ax.loglog([p[0] for p in part], [p[1] for p in part], marker, color=colour,
                          mfc=face, ls="none", label=label + suffix)
    ax.set_title(f"({letter}) unknowns (plate: final level; lattice: 3 per vertex)",
                 fontsize=9)
    ax.set_xlabel("h / R")
    ax.set_ylabel("degrees of freedom")
    ax.legend(fontsize=6)


def scaling_figure(summary: dict):
    """The study's figure: a labelled log-log panel per measure of :data:`MEASURES`
    ((a), (b), ...) and one of the unknowns per point.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(MEASURES) + 1
    fig, axes = plt.subplots((n + 1) // 2, 2, figsize=(11, 3.6 * ((n + 1) // 2)))
    axes = axes.ravel()
    for i, name in enumerate(MEASURES):
        _panel(axes[i], name, summary, "abcdefghij"[i])
    _dofs_panel(axes[len(MEASURES)], summary["rows"], "abcdefghij"[len(MEASURES)])
    for ax in axes[n:]:
        ax.remove()
    fig.tight_layout()
    return fig


def _plot(path: Path, summary: dict) -> None:
    """scaling.png (:func:`scaling_figure`), written atomically."""
    import matplotlib.pyplot as plt

    fig = scaling_figure(summary)
    tmp = path.with_name("." + path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def _num(v) -> str:
    """A table cell: |v| to 4 figures, '–' for None or non-finite."""
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f"{abs(v):.4g}" if isinstance(v, float) else str(v)


def _setup_lines(summary: dict) -> list[str]:
    """The report's scene line: the lattice series and the plate's points and meshes."""
    spec, rows = summary["spec"], summary["rows"]
    lat = []
    for size in sorted({r["sheet_size"] for r in rows if r["model"] == "lattice"}):
        sel = sorted((r for r in rows if r["model"] == "lattice" and r["sheet_size"] == size),
                     key=lambda r: -r["h_over_R"])
        hs = ", ".join(f"{r['h']:g}" for r in sel)
        lat.append(f"R_p = {size:g}, R = {sel[0]['rim_radius']:g}: h = {hs} "
                   f"(h/R {sel[0]['h_over_R']:.2g} … {sel[-1]['h_over_R']:.2g})")
    fem = [r for r in rows if r["model"] == "fem"]
    where = f" on R_p = {fem[0]['sheet_size']:g}, R = {fem[0]['rim_radius']:g}" if fem else ""
    if fem_refinement(spec) == "adaptive":
        mesh = ("adaptive refinement at the plate's defaults, each point checked against "
                "its own ladder (fem.tolerance)")
    else:
        mesh = (f"fixed mesh {spec['fem_mesh']:g}, continuation "
                f"{list(spec.get('fem_continuation', []))}, rim and core sizes from the "
                "boundary layers")
    return [f"Scene: preset `{spec['preset']}`; lattice {'; '.join(lat) or 'none'}.",
            f"FEM h/R = {list(spec['fem_h_over_R'])}{where} (mirror half sheet, {mesh}).", ""]


def _verdict_lines(summary: dict) -> list[str]:
    lines = ["## Which claim about K_rim/K0", ""]
    for name, v in summary["verdict"].items():
        lines += [f"### {LABELS[name]}", ""]
        lines += [f"- **{'lattice vs fem' if k == 'models' else k}**: {t}" for k, t in v.items()]
        lines.append("")
    lines += ["## Where the models disagree", "", "| measure | lattice vs fem |", "|---|---|"]
    lines += [f"| {name} | {t} |" for name, t in summary["agreement"].items()]
    return lines + [""]


def _fit_lines(summary: dict) -> list[str]:
    lines = ["## Fits |y| = A (h/R)^p (95 % CI on p; fitted points)", "",
             "| fit | measure | p | CI | n | h/R range |", "|---|---|---|---|---|---|"]
    for model, fs in {**summary["fits"], **summary.get("series_fits", {})}.items():
        for name, f in fs.items():
            if f is None:
                lines.append(f"| {model} | {name} | – | – | <3 | – |")
                continue
            lines.append(f"| {model} | {name} | {f['exponent']:.3f} | "
                         f"[{f['exponent_ci'][0]:.3f}, {f['exponent_ci'][1]:.3f}] | {f['n']} | "
                         f"{f['x_range'][0]:.3g}–{f['x_range'][1]:.3g} |")
    return lines + [""]


def _point_lines(summary: dict) -> list[str]:
    lines = ["## Points", "",
             "| model | R_p | h/R | status | lifted | ladder | levels | dofs | fitted | "
             + " | ".join(MEASURES) + " | message |",
             "|" + "---|" * (10 + len(MEASURES))]
    for r in summary["rows"]:
        ladder = {True: "met", False: "NOT met", None: "–"}[r.get("adaptivity_met")]
        lines.append(f"| {r['model']} | {r['sheet_size']:g} | {r['h_over_R']:.3g} | "
                     f"{r['status']} | {_num(r.get('lifted_regions'))} | {ladder} | "
                     f"{_num(r.get('adaptivity_levels'))} | {_num(r.get('final_dofs'))} | "
                     f"{'yes' if r.get('fitted') else '**no**'} | "
                     + " | ".join(_num(r.get(n)) for n in MEASURES)
                     + f" | {r.get('message') or ''} |")
    unfit = [r for r in summary["rows"] if not r.get("fitted")]
    lines += ["", "## Not fitted", ""]
    lines += [f"- {r['model']} R_p = {r['sheet_size']:g}, h/R = {r['h_over_R']:.3g}: "
              f"{r.get('not_fitted')}" + (f" ({r['adaptivity_summary']})"
                                          if r.get("adaptivity_summary") else "")
              for r in unfit] or ["- none"]
    return lines + ["", "Points not converged, with other than one lifted region, or (adaptive "
                    "plate) whose ladder did not meet fem.tolerance are listed and marked, "
                    "not fitted.", ""]


def _report(summary: dict) -> str:
    """report.md: set-up, the verdict, where the models disagree, fits and points."""
    return "\n".join(["# Thickness scaling", ""] + _setup_lines(summary)
                     + _verdict_lines(summary) + _fit_lines(summary) + _point_lines(summary))
