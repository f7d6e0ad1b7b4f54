"""``dcone compare``: one physical scene on both models, measure by measure.

The lattice runs the scene as given; the FEM runs the same scene with the
lattice-equivalent plate (Y2D = 2k/sqrt3, nu = 1/3, D = sqrt3 J/2; kappa_G from
``material.gaussian_modulus``). Both results go through the same curvature and
shape module; ``compare.json`` lists every measure of the result contract for
both with their relative difference, and the FEM's deficit-based band integrals
beside its continuum (det grad grad w) ones.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np

from compare.config import Scene, validate_scene
from compare.run import json_ready, run_or_reuse

MEASURES = [
    ("epsilon",), ("push_force",), ("profile_slope_OP",), ("aperture_deg",),
    ("lifted_regions",), ("buckled_axis_deg",),
    ("energy", "stretch"), ("energy", "bend"), ("energy", "total"),
    ("curvature", "K_rim_over_K0"), ("curvature", "Crr_over_Ctt_rim"),
    ("curvature", "negative_band_width"), ("curvature", "r_contact"),
] + [("curvature", region, q) for region in ("sector_band", "core", "rim_region", "edge_region")
     for q in ("int_K", "int_abs_K")]


def get_path(d, path):
    """``d[path[0]][path[1]]...``, or None where a key is missing."""
    for p in path:
        if not isinstance(d, dict) or p not in d:
            return None
        d = d[p]
    return d


def rel_diff(a, b):
    """(b - a) / |a| (FEM against lattice); None when undefined."""
    if a is None or b is None:
        return None
    a, b = float(a), float(b)
    if not (np.isfinite(a) and np.isfinite(b)) or a == 0:
        return None
    return (b - a) / abs(a)


def compare_results(lat: dict, fem: dict) -> dict:
    """Both values and the relative difference for every measure in :data:`MEASURES`."""
    out = {}
    for path in MEASURES:
        a, b = get_path(lat, path), get_path(fem, path)
        out[".".join(path)] = dict(lattice=a, fem=b, rel_diff=rel_diff(a, b))
    cc = fem.get("curvature_continuum", {})
    fem_k = {}
    for region in ("sector_band", "core", "rim_region", "edge_region"):
        d = get_path(fem, ("curvature", region))
        h = cc.get(region)
        if d and h:
            fem_k[region] = dict(deficit=d, hessian=h,
                                 rel_diff_int_K=rel_diff(d["int_K"], h["int_K"]))
    return dict(measures=out, fem_deficit_vs_hessian=fem_k)


def scenes_for(scene: Scene) -> tuple[Scene, Scene]:
    """The lattice scene and the FEM scene of one physical set-up."""
    doc = scene.model_dump()
    lat = copy.deepcopy(doc)
    lat["model"] = "lattice"
    fem = copy.deepcopy(doc)
    fem["model"] = "fem"
    return validate_scene(lat), validate_scene(fem)


def run_comparison(scene: Scene, out: Path, progress=None, log=None) -> dict:
    """Run (or reuse) both models and write compare.json, figures and report.md."""
    from compare import figures

    out = Path(out)
    lat_scene, fem_scene = scenes_for(scene)
    if log:
        log("lattice ...")
    lat, lat_surf = run_or_reuse(lat_scene, out / "lattice", progress)
    if log:
        log("fem ...")
    fem, fem_surf = run_or_reuse(fem_scene, out / "fem", progress)
    cmp = compare_results(lat, fem)
    cmp["scene"] = scene.model_dump()
    cmp["converged"] = dict(lattice=lat["converged"], fem=fem["converged"])
    R = scene.rim.radius
    figs = {}
    from compare.measures import dcone_measures

    mats = {}
    for name, res, surf in (("lattice", lat, lat_surf), ("fem", fem, fem_surf)):
        mats[name] = dcone_measures(surf["reference"], surf["points"], surf["triangles"], R,
                                    res["epsilon"])
    figs["profiles"] = figures.overlay_profiles(
        [(k, m["fields"]["op_rho"], m["fields"]["op_z"]) for k, m in mats.items()], R,
        out / "profiles_OP.png")
    figs["bands"] = figures.fig4_bands(
        [(k, m["curvature"]["bands"]) for k, m in mats.items()], out / "bands.png")
    figs["density"] = figures.density_pair(
        [(k, s["reference"], s["triangles"], mats[k]["fields"]["K"], mats[k]["curvature"]["K0"])
         for k, s in (("lattice", lat_surf), ("fem", fem_surf))], R, out / "density.png")
    cmp["figures"] = {k: v.name for k, v in figs.items()}
    cmp = json_ready(cmp)
    (out / "compare.json").write_text(json.dumps(cmp, indent=2, allow_nan=False) + "\n")
    (out / "report.md").write_text(_report(cmp))
    return cmp


def _fmt(v):
    from compare.paper import fmt

    return fmt(v, 4)


def _report(cmp: dict) -> str:
    lines = ["# Lattice against FEM on one scene", "",
             f"Converged: lattice {cmp['converged']['lattice']}, FEM {cmp['converged']['fem']}.",
             "", "| measure | lattice | FEM | (FEM − lattice)/\\|lattice\\| |", "|---|---|---|---|"]
    for name, v in cmp["measures"].items():
        lines.append(f"| {name} | {_fmt(v['lattice'])} | {_fmt(v['fem'])} | "
                     f"{_fmt(v['rel_diff'])} |")
    lines += ["", "## FEM: angle-deficit against continuum (det ∇∇w) band integrals", "",
              "| region | ∫K deficit | ∫K det∇∇w | rel. diff |", "|---|---|---|---|"]
    for region, v in cmp["fem_deficit_vs_hessian"].items():
        lines.append(f"| {region} | {_fmt(v['deficit']['int_K'])} | "
                     f"{_fmt(v['hessian']['int_K'])} | {_fmt(v['rel_diff_int_K'])} |")
    lines += ["", "## Figures", ""] + [f"![{k}]({n})" for k, n in cmp["figures"].items()]
    return "\n".join(lines) + "\n"
