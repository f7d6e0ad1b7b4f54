"""``dcone apertures``: the h → 0 limit of the fold's aperture, measured.

Each model's three apertures (``aperture_deg`` by the gap threshold,
``aperture_profile_deg`` where the generator-slope profile meets the contact
slope, ``aperture_force_deg`` between the rim-reaction peaks), ψ(0)/ε (the
median over radii of ``fold_profile.profiles[*].psi_axis_over_eps``), the cone
bending integral I, the energy's shares by term (stretch, bend, rim) and by
region (core, cone, rim layer, flange: ``energy_by_region``'s shares of the
measured elastic total, :func:`compare.measures.energy.energy_by_region`) are
collected against ln(R/R_c), R_c = h^(1/3) R^(2/3) (so ln(R/R_c) = ln(R/h)/3),
over

- the lattice on the paper scene (R_p = 60, R = 38, ε = 0.095) over the paper's
  h series and below it,
- the lattice at h = 0.102 with R_p/R from 1.4 to 3 (R = 43 ... 20 on R_p = 60),
- the FvK plate (mirror half sheet, rim and core element sizes from the
  boundary-layer widths) over h/R,
- the ideal inextensible cone at each scene's R, R_p and ε: the asymptote.

Fits, per model and measure, over the converged one-fold points: y = a + b x
with x = 1/ln(R/R_c) by ordinary least squares, the intercept a (the value
extrapolated to 1/ln → 0) with a Student-t interval; and |y − y_ideal| =
A (h/R)^p (:func:`compare.studies.scaling.power_law_fit`). The verdict says
whether each model's extrapolated value approaches the ideal's (the interval
contains it) or stays away by how much.

:func:`run_apertures` runs and summarises; :func:`summarise` collects and writes
``apertures.json``, ``apertures.csv``, ``apertures.png`` and ``report.md`` from
the run directories alone (so that a partial study can be written).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from compare.measures.energy import REGIONS
from compare.scene.config import load_scene
from compare.scene.report import get_path
from compare.scene.run import core_radius
from compare.scene.sweep import point_hash, point_status
from compare.studies.scaling import fem_overrides, power_law_fit

# name -> (path in result.json, unit in the verdict)
MEASURES = {
    "aperture_force_deg": (("aperture_force_deg",), "°"),
    "aperture_profile_deg": (("aperture_profile_deg",), "°"),
    "aperture_deg": (("aperture_deg",), "°"),
    "psi0_over_eps": (None, ""),  # the median of the fold profile's psi_axis_over_eps
    "I": (("cone_bending_integral",), ""),
}
TERMS = ("stretch", "bend", "rim")
# region of energy_by_region -> its row's column (the rim *term* is rim_share)
REGION_SHARES = {"core": "core_share", "cone": "cone_share", "rim": "rim_layer_share",
                 "flange": "flange_share"}

FULL = dict(
    preset="paper",
    lattice_h=[0.2, 0.15, 0.102, 0.07, 0.05, 0.035, 0.025],
    radius_h=0.102, lattice_R=[43.0, 38.0, 30.0, 25.0, 20.0],
    # the adaptive plate at its defaults (the scenes of dcone scaling's plate
    # points, so that one study reuses the other's runs)
    fem_h_over_R=[1e-2, 3e-3, 1e-3, 3e-4, 1e-4],
    fem_refinement="adaptive", fem_maxiter=400,
)
QUICK = dict(
    preset="small",
    lattice_h=[0.2, 0.14, 0.1],
    radius_h=None, lattice_R=[],
    fem_h_over_R=[],
    fem_refinement="fixed", fem_mesh=2.0, fem_continuation=[],
)


def apertures_points(spec: dict) -> list:
    """(params, Scene) for every point of the study, each once.

    ``spec``: ``preset``, ``lattice_h`` (the thickness series at the preset's
    R), ``radius_h`` and ``lattice_R`` (the radius series at one h),
    ``fem_h_over_R`` with ``fem_refinement`` ("adaptive", or "fixed" with
    ``fem_mesh`` and ``fem_continuation``: :func:`compare.studies.scaling.fem_overrides`),
    optionally ``fem_maxiter`` and ``set`` (overrides for every point). The ideal cone is
    added at every distinct R (its shape does not depend on h). ``params`` holds
    ``model``, ``h``, ``R`` and ``R_p``.
    """
    common = list(spec.get("set", []))
    base = load_scene(preset=spec["preset"], overrides=common)
    R0, h0 = float(base.rim.radius), float(base.sheet.thickness)
    R_p = float(base.sheet.size) * base.sheet.spacing
    points, seen = [], set()

    def add(model, h, R, extra=()):
        key = (model, round(h, 12), round(R, 12))
        if key in seen:
            return
        seen.add(key)
        sc = load_scene(preset=spec["preset"], model=model, overrides=common + list(extra) + [
            f"sheet.thickness={h!r}", f"rim.radius={R!r}"])
        points.append((dict(model=model, h=h, R=R, R_p=R_p), sc))

    radii = [R0] + [float(r) for r in spec["lattice_R"]]
    for R in radii:
        add("ideal", h0 if spec.get("radius_h") is None else float(spec["radius_h"]), R)
    for h in spec["lattice_h"]:
        add("lattice", float(h), R0)
    for R in spec["lattice_R"]:
        add("lattice", float(spec["radius_h"]), float(R))
    for t in spec["fem_h_over_R"]:
        h = t * R0
        add("fem", h, R0, fem_overrides(spec, h, R0))
    return points


def linear_fit(x, y, confidence: float = 0.95) -> dict | None:
    """Fit y = a + b x by ordinary least squares, with Student-t intervals.

    Parameters
    ----------
    x, y : array_like
        The points; non-finite ones are left out.
    confidence : float
        The intervals' confidence level.

    Returns
    -------
    dict or None
        ``intercept`` a and ``intercept_ci`` (lo, hi), ``slope`` b and
        ``slope_ci``, ``n``, ``x_range``, ``confidence``; None with fewer than
        three finite points or a single x.
    """
    from scipy import stats

    x = np.asarray([np.nan if v is None else v for v in x], dtype=float)
    y = np.asarray([np.nan if v is None else v for v in y], dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0:
        return None
    fit = stats.linregress(x[ok], y[ok])
    t = float(stats.t.ppf(0.5 + confidence / 2, ok.sum() - 2))
    ha, hb = t * float(fit.intercept_stderr), t * float(fit.stderr)
    a, b = float(fit.intercept), float(fit.slope)
    return dict(intercept=a, intercept_ci=(a - ha, a + ha), slope=b, slope_ci=(b - hb, b + hb),
                n=int(ok.sum()), x_range=(float(x[ok].min()), float(x[ok].max())),
                confidence=confidence)


def approach_verdict(fit: dict | None, target: float | None, unit: str = "") -> str:
    """"approaches" if the fit's intercept interval holds ``target``, else
    "stays away by X ± Y" (X the intercept − target, Y the interval's half-width)."""
    if fit is None:
        return "too few converged one-fold points to fit"
    if target is None or not np.isfinite(target):
        return "no ideal value to compare with"
    lo, hi = fit["intercept_ci"]
    a = fit["intercept"]
    ext = f"extrapolated {a:.4g} [{lo:.4g}, {hi:.4g}]{unit} vs the ideal's {target:.4g}{unit}"
    if lo <= target <= hi:
        return f"approaches: {ext}"
    return f"stays away by {a - target:+.3g} ± {(hi - lo) / 2:.2g}{unit}: {ext}"


def _psi0(res: dict) -> float | None:
    vals = [p.get("psi_axis_over_eps") for p in (res.get("fold_profile") or {}).get(
        "profiles", [])]
    vals = [v for v in vals if v is not None and np.isfinite(v)]
    return float(np.median(vals)) if vals else None


def _row(params: dict, runs: Path, scene) -> dict:
    h, R = params["h"], params["R"]
    d = runs / point_hash(scene)
    row = dict(params, eps=float(scene.push.deflection), h_over_R=h / R,
               Rp_over_R=params["R_p"] / R, ln_R_over_Rc=math.log(R / core_radius(h, R)),
               hash=d.name, status=point_status(runs, d.name))
    row["inv_ln"] = 1 / row["ln_R_over_Rc"]
    res_path = d / "result.json"
    if res_path.exists():
        res = json.loads(res_path.read_text())
        ad = res.get("adaptivity") or {}
        row.update(message=res.get("message"), lifted_regions=res.get("lifted_regions"),
                   wall_seconds=res.get("wall_seconds"), adaptivity_met=ad.get("met"),
                   adaptivity_summary=ad.get("summary"))
        for name, (path, _) in MEASURES.items():
            v = _psi0(res) if path is None else get_path(res, path)
            row[name] = None if v is None or not np.isfinite(v) else float(v)
        e = res.get("energy") or {}
        total = e.get("total")
        row["energy_total"] = total
        for term in TERMS:
            row[f"{term}_share"] = (e[term] / total if total and e.get(term) is not None
                                    else None)
        by_region = res.get("energy_by_region") or {}
        for reg in REGIONS:
            row[REGION_SHARES[reg]] = (by_region.get(reg) or {}).get("share_of_total")
        ex = res.get("exact")
        if ex:
            row["exact_aperture_deg"] = ex.get("aperture_deg")
            row["exact_I"] = ex.get("cone_bending_integral")
    elif row["status"] == "failed":
        row["message"] = json.loads(d.with_name(d.name + ".failed.json").read_text())["error"]
    return row


def collect(points: list, runs: Path) -> list[dict]:
    """One row per point: the parameters, ln(R/R_c), status and every measure."""
    return [_row(params, Path(runs), scene) for params, scene in points]


def _good(r: dict) -> bool:
    """Fitted: converged, one fold, and an adaptive plate's ladder check met."""
    if r["status"] != "done":
        return False
    if r["model"] == "ideal":
        return True
    return r.get("lifted_regions") == 1 and r.get("adaptivity_met") is not False


def series(rows: list[dict], spec: dict) -> dict[str, list[dict]]:
    """The fitted series: ``lattice`` (the thickness series at the preset's R),
    ``lattice_radius`` (R_p/R at ``radius_h``), ``fem``; converged one-fold rows."""
    R0 = rows[0]["R"] if rows else None
    lat = [r for r in rows if r["model"] == "lattice" and _good(r)]
    out = dict(lattice=[r for r in lat if r["R"] == R0 and r["h"] in spec["lattice_h"]])
    if spec["fem_h_over_R"]:
        out["fem"] = [r for r in rows if r["model"] == "fem" and _good(r)]
    if spec.get("radius_h") is not None and spec["lattice_R"]:
        out["lattice_radius"] = [r for r in lat if r["h"] == spec["radius_h"]]
    return out


def ideal_of(rows: list[dict], R: float) -> dict | None:
    """The ideal cone's row at rim radius R."""
    for r in rows:
        if r["model"] == "ideal" and r["R"] == R and r["status"] == "done":
            return r
    return None


def fit_all(rows: list[dict], spec: dict) -> dict:
    """Per series and measure: the linear fit in 1/ln(R/R_c) (in R_p/R for the
    radius series), the power-law fit of |y − ideal| in h/R, and the verdict."""
    fits = {}
    for name, sel in series(rows, spec).items():
        fits[name] = {}
        for m, (_, unit) in MEASURES.items():
            radius = name == "lattice_radius"
            x = [r["Rp_over_R"] if radius else r["inv_ln"] for r in sel]
            lin = linear_fit(x, [r.get(m) for r in sel])
            ideal = ideal_of(rows, sel[0]["R"]) if sel else None
            target = None if ideal is None else ideal.get(m)
            f = dict(linear=lin, ideal=target)
            if radius:
                f["verdict"] = _trend(lin, unit)
            else:
                dev = [None if r.get(m) is None or target is None else r[m] - target
                       for r in sel]
                f["power"] = power_law_fit([r["h_over_R"] for r in sel],
                                           [np.nan if v is None else v for v in dev])
                f["verdict"] = approach_verdict(lin, target, unit)
            fits[name][m] = f
    return fits


def _trend(fit: dict | None, unit: str) -> str:
    if fit is None:
        return "too few converged one-fold points to fit"
    lo, hi = fit["slope_ci"]
    word = "no trend" if lo <= 0 <= hi else ("rises" if fit["slope"] > 0 else "falls")
    return (f"{word} with R_p/R: slope {fit['slope']:.3g} [{lo:.3g}, {hi:.3g}]{unit} per unit "
            f"R_p/R over [{fit['x_range'][0]:.3g}, {fit['x_range'][1]:.3g}]")


def energy_trend(rows: list[dict], spec: dict) -> dict[str, str]:
    """Each series' energy shares (stretch, bend, rim) at its two ends, in words."""
    out = {}
    for name, sel in series(rows, spec).items():
        if not sel:
            continue
        key = "Rp_over_R" if name == "lattice_radius" else "h_over_R"
        a, b = sorted(sel, key=lambda r: -r[key])[0], sorted(sel, key=lambda r: -r[key])[-1]

        def shares(r):
            return ", ".join(f"{t} {100 * r[f'{t}_share']:.1f} %" for t in TERMS
                             if r.get(f"{t}_share") is not None)
        top = max(TERMS, key=lambda t: b.get(f"{t}_share") or 0)
        out[name] = (f"{key} = {a[key]:.3g}: {shares(a)}; {key} = {b[key]:.3g}: {shares(b)} "
                     f"(the largest at the end: {top})")
    return out


def region_trend(rows: list[dict], spec: dict) -> dict[str, str]:
    """Each series' shares of the measured elastic energy by region (core,
    cone, rim layer, flange; ``energy_by_region``) at every point, in words,
    from the largest h/R (R_p/R) to the smallest, with the region holding the
    most at the last point."""
    out = {}
    for name, sel in series(rows, spec).items():
        key = "Rp_over_R" if name == "lattice_radius" else "h_over_R"
        sel = sorted((r for r in sel if r.get("core_share") is not None), key=lambda r: -r[key])
        if not sel:
            continue
        cols = list(REGION_SHARES.items())
        pts = ["{} = {:.3g}: {}".format(key, r[key], ", ".join(
            f"{reg} {100 * r[c]:.1f} %" for reg, c in cols)) for r in sel]
        top = max(cols, key=lambda rc: sel[-1][rc[1]])[0]
        out[name] = "; ".join(pts) + f" (the largest at the end: {top})"
    return out


def run_apertures(out: Path, executor, quick: bool = False, progress=None,
                  spec: dict | None = None) -> dict:
    """Run (or reuse) every point under ``OUT/runs``, then :func:`summarise`.

    ``spec`` replaces :data:`FULL` / :data:`QUICK` (tests, custom studies).
    """
    from compare.scene.sweep import run_sweep

    if spec is None:
        spec = QUICK if quick else FULL
    points = apertures_points(spec)
    # the ideal (instant), then the lattice, the plate last: its thinnest sheets
    # are the longest and a study stopped then still has the rest
    sweep = dict(base=spec["preset"], set={}, grid={}, keys=["model", "h", "R", "R_p"],
                 points=points)
    run_sweep(sweep, Path(out) / "runs", executor, progress)
    return summarise(out, spec)


def summarise(out: Path, spec: dict) -> dict:
    """Collect the rows from ``OUT/runs``, fit, write the outputs, return the summary."""
    rows = collect(apertures_points(spec), Path(out) / "runs")
    fits = fit_all(rows, spec)
    summary = dict(spec=spec, rows=rows, fits=fits, energy=energy_trend(rows, spec),
                   energy_regions=region_trend(rows, spec),
                   verdict={s: {m: f["verdict"] for m, f in fs.items()}
                            for s, fs in fits.items()})
    write_apertures(Path(out), summary)
    return summary


def write_apertures(out: Path, summary: dict) -> None:
    """apertures.json, apertures.csv, apertures.png and report.md (each atomically)."""
    from compare.scene.output import atomic_write_csv, atomic_write_text

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "apertures.json",
                      json.dumps(summary, indent=2, default=str) + "\n")
    atomic_write_csv(out / "apertures.csv", summary["rows"])
    _plot(out / "apertures.png", summary)
    atomic_write_text(out / "report.md", _report(summary))


LABELS = {"aperture_force_deg": "aperture, rim-force peaks (°)",
          "aperture_profile_deg": "aperture, slope profile (°)",
          "psi0_over_eps": "ψ(0) / ε", "I": "cone bending integral I"}
STYLE = {"lattice": ("o", "C0", "lattice, h series"), "fem": ("s", "C1", "plate (FvK)")}


def _plot(path: Path, summary: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows, fits = summary["rows"], summary["fits"]
    R0 = rows[0]["R"]
    ideal = ideal_of(rows, R0)
    sel = series(rows, summary["spec"])
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    for ax, m in zip(axes.ravel(), LABELS, strict=True):
        for name, (marker, color, label) in STYLE.items():
            pts = [r for r in sel.get(name, []) if r.get(m) is not None]
            if pts:
                ax.plot([r["inv_ln"] for r in pts], [r[m] for r in pts], marker, color=color,
                        label=label)
            shut = [r for r in rows if r["model"] == name and r["R"] == R0
                    and r["status"] == "done" and r.get("lifted_regions") != 1
                    and r.get(m) is not None]
            if shut:  # more than one lifted region: shown, not fitted
                ax.plot([r["inv_ln"] for r in shut], [r[m] for r in shut], marker, mfc="none",
                        color=color, label=f"{label}, >1 lifted region (not fitted)")
            fit = fits.get(name, {}).get(m, {}).get("linear")
            if fit:
                xs = np.linspace(0, fit["x_range"][1], 20)
                lo, hi = fit["intercept_ci"]
                ax.plot(xs, fit["intercept"] + fit["slope"] * xs, "-", color=color, lw=0.8,
                        label=f"fit → {fit['intercept']:.4g} [{lo:.4g}, {hi:.4g}]")
        rad = [r for r in sel.get("lattice_radius", []) if r.get(m) is not None]
        if rad:
            ax.plot([r["inv_ln"] for r in rad], [r[m] for r in rad], "^", color="C2",
                    label=f"lattice, R_p/R {min(r['Rp_over_R'] for r in rad):.2f}–"
                          f"{max(r['Rp_over_R'] for r in rad):.2f}")
        if ideal is not None and ideal.get(m) is not None:
            ax.axhline(ideal[m], color="grey", ls="--", label=f"ideal (same rule) {ideal[m]:.4g}")
        exact = (ideal or {}).get("exact_aperture_deg" if m.startswith("aperture") else
                                  "exact_I" if m == "I" else "")
        if exact is not None:
            ax.axhline(exact, color="k", ls=":", label=f"ideal, exact {exact:.4g}")
        ax.set_xlim(left=0)
        ax.set_xlabel("1 / ln(R / R_c)")
        ax.set_ylabel(LABELS[m])
        ax.legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_name("." + path.name + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def _f(v, spec=".4g") -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return format(v, spec) if isinstance(v, float) else str(v)


def _report(summary: dict) -> str:
    spec, rows = summary["spec"], summary["rows"]
    lines = ["# The h → 0 limit of the aperture", "",
             f"Scene: preset `{spec['preset']}`; lattice h = {spec['lattice_h']}; radius "
             f"series R = {spec['lattice_R']} at h = {spec['radius_h']}; plate h/R = "
             f"{spec['fem_h_over_R']}. x = 1/ln(R/R_c), R_c = h^(1/3) R^(2/3).", "",
             "## Verdict (extrapolation to 1/ln(R/R_c) → 0, 95 % interval)", ""]
    for name, vs in summary["verdict"].items():
        for m, v in vs.items():
            lines.append(f"- **{name}**, {m}: {v}")
    lines += ["", "## Energy shares along each series", ""]
    lines += [f"- **{k}**: {v}" for k, v in summary["energy"].items()]
    lines += ["", "## Energy shares by region along each series", "",
              "Of the elastic energy measured on each deformed surface by one rule "
              "(`energy_by_region`): core r < R_c, cone up to R − √(hR), rim layer "
              "|r − R| ≤ √(hR), flange beyond. On the plate the measured stretching is "
              "the exact metric of its P1 surface, many times its own FvK stretching, so "
              "its shares lean to where that is largest.", ""]
    lines += [f"- **{k}**: {v}" for k, v in summary.get("energy_regions", {}).items()]
    lines += ["", "## Power of h/R: |y − ideal| = A (h/R)^p (95 % CI on p)", "",
              "| series | measure | p | CI | n |", "|---|---|---|---|---|"]
    for name, fs in summary["fits"].items():
        for m, f in fs.items():
            p = f.get("power")
            if "power" in f:
                lines.append(f"| {name} | {m} | {_f(p and p['exponent'], '.3f')} | " + (
                    f"[{p['exponent_ci'][0]:.3f}, {p['exponent_ci'][1]:.3f}] | {p['n']} |"
                    if p else "– | <3 |"))
    cols = ["model", "h", "R", "Rp_over_R", "ln_R_over_Rc", "status", "lifted_regions",
            "aperture_force_deg", "aperture_profile_deg", "aperture_deg", "psi0_over_eps", "I",
            "stretch_share", "bend_share", "rim_share", *REGION_SHARES.values(),
            "wall_seconds"]
    lines += ["", "## Points", "", "| " + " | ".join(cols) + " | message |",
              "|" + "---|" * (len(cols) + 1)]
    for r in rows:
        lines.append("| " + " | ".join(_f(r.get(c)) for c in cols) +
                     f" | {r.get('message') or ''} |")
    ideal = ideal_of(rows, rows[0]["R"]) if rows else None
    if ideal:
        lines += ["", f"The ideal cone at R = {ideal['R']:g}: exact 2θ1 = "
                  f"{_f(ideal.get('exact_aperture_deg'))}°, exact I = "
                  f"{_f(ideal.get('exact_I'))}; by the same rules on its drawn surface: "
                  f"profile aperture {_f(ideal.get('aperture_profile_deg'))}°, gap aperture "
                  f"{_f(ideal.get('aperture_deg'))}°, ψ(0)/ε "
                  f"{_f(ideal.get('psi0_over_eps'))}, I {_f(ideal.get('I'))}."]
    lines += ["", "Points not converged or with more than one lifted region are listed "
              "but not fitted.", ""]
    return "\n".join(lines)
