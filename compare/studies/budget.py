"""``dcone budget``: the lattice-plate difference, one modelling choice at a time.

The chain starts from the plate at the scene's defaults and changes one
modelling choice per step until it is the lattice, then refines the lattice
at fixed geometry (h/R, rho/R, epsilon): the scene scaled by s = 1, 2, ...
in lattice spacings, so that h/a = s h_1 grows toward the continuum. Every
measure is dimensionless (integrals of K, K/K0, slopes over epsilon, the push
force as F R / kappa, energies over kappa, angles in degrees), so the plate,
which is scale-free, is solved once and the lattice's values at every s are
comparable with it.

Each step's ``change`` of a measure is (m_step - m_previous) / |m_0| (m_0 the
plate at its defaults; degrees for angles), so the steps telescope: their sum
is the total difference (m_last - m_0) / |m_0|, and the ``residual`` of the
check is round-off. ``remaining`` after a step is (m_last - m_step) / |m_0|:
what the later steps still have to explain.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from compare.scene.config import Scene, validate_scene
from compare.scene.report import fmt, get_path, json_ready
from compare.scene.report import table_row as row

# (name, path in result.json, kind): "ratio" measures are divided by a scale
# in the result (below), "angle" ones are compared in degrees
MEASURES = [
    ("push_force", ("push_force",), "force"),
    ("slope_OP", ("profile_slope_OP",), "slope"),
    ("sector_int_K", ("curvature", "sector_band", "int_K"), "plain"),
    ("sector_int_abs_K", ("curvature", "sector_band", "int_abs_K"), "plain"),
    ("rim_int_K", ("curvature", "rim_region", "int_K"), "plain"),
    ("rim_int_abs_K", ("curvature", "rim_region", "int_abs_K"), "plain"),
    ("core_int_K", ("curvature", "core", "int_K"), "plain"),
    ("K_rim_over_K0", ("curvature", "K_rim_over_K0"), "plain"),
    ("aperture_deg", ("aperture_deg",), "angle"),
    ("aperture_profile_deg", ("aperture_profile_deg",), "angle"),
    ("aperture_force_deg", ("aperture_force_deg",), "angle"),
    ("energy_stretch", ("energy", "stretch"), "energy"),
    ("energy_bend", ("energy", "bend"), "energy"),
    ("energy_rim", ("energy", "rim"), "energy"),
]
MATCHED_PUSH_RADIUS = 2.0  # rho in lattice spacings at s = 1: the lattice's punch holds 18 vertices


@dataclass(frozen=True)
class Step:
    """One link of the chain: its name, the model it runs and the scene's overrides."""

    name: str
    what: str
    doc: dict


def _bending(result: dict) -> float | None:
    p = result.get("parameters", {})
    return p.get("bending_modulus", p.get("bending"))


def dimensionless(result: dict) -> dict:
    """The budget's measures of one ``result.json``, free of the lattice spacing.

    ``push_force`` F R / kappa, ``slope_OP`` the OP slope over epsilon, energies
    E / kappa; integrals of K, K/K0 and angles as they are.
    """
    kappa, R = _bending(result), get_path(result, ("parameters", "R"))
    eps = result.get("epsilon")
    out = {}
    for name, path, kind in MEASURES:
        v = get_path(result, path)
        if v is None or (kind == "force" and not (kappa and R)) or \
                (kind == "energy" and not kappa) or (kind == "slope" and not eps):
            out[name] = None
            continue
        scale = {"force": R / kappa if kappa else None, "energy": 1 / kappa if kappa else None,
                 "slope": 1 / eps if eps else None}.get(kind, 1.0)
        out[name] = float(v) * scale
    return out


def scaled(doc: dict, s: float) -> dict:
    """The scene ``doc`` with every length scaled by ``s`` (lattice spacings):
    sheet, thickness, rim radius and push radius; the rim stand-off stays in
    spacings (the lattice's potential acts at one spacing)."""
    d = json.loads(json.dumps(doc))
    d["sheet"]["size"] = int(round(d["sheet"]["size"] * s))
    d["sheet"]["thickness"] = d["sheet"]["thickness"] * s
    d["rim"]["radius"] = d["rim"]["radius"] * s
    if d["push"].get("radius") not in (None, "auto"):
        d["push"]["radius"] = d["push"]["radius"] * s
    return d


def budget_steps(scene: Scene, resolutions=(1, 2, 3, 4, 5, 6), plate_mesh=None,
                 push_radius: float = MATCHED_PUSH_RADIUS) -> list[Step]:
    """The chain from the plate at its defaults to the finest lattice.

    Steps: the plate as the scene sets it; the push matched (a rigid flat punch
    of radius ``push_radius`` a on both models, at s = 1); the plate's
    Gaussian modulus set to the lattice's -4 kappa / 3; the plate's rim the
    lattice's potential (at its stand-off, epsilon measured from the
    force-weighted contact height as on the lattice), started from the
    previous step's penalty plate lowered by the stand-off (``fem.start =
    "penalty"``: from the developable cone the potential-rim plate can fall into
    another number of lifted regions, and the step would compare two minima);
    the lattice at s = 1; the lattice at each further resolution s.
    """
    base = scene.model_dump()
    if plate_mesh is not None:
        base["fem"]["mesh_size"] = float(plate_mesh)
    if base["fem"]["refinement"] == "auto":
        # one mesh for every plate step: a step's change is its modelling
        # choice's, not a re-meshing's
        base["fem"]["refinement"] = "fixed"
    plate = dict(base, model="fem")
    punch = json.loads(json.dumps(plate))
    punch["push"]["radius"] = float(push_radius)
    kg = json.loads(json.dumps(punch))
    kg["material"]["gaussian_modulus"] = "lattice"
    pot = json.loads(json.dumps(kg))
    pot["rim"]["model"] = "potential"
    pot["fem"]["start"] = "penalty"
    steps = [Step("plate defaults", "fem", plate),
             Step(f"push: flat punch rho = {push_radius:g} a on both", "fem", punch),
             Step("kappa_G: the lattice's -4 kappa/3", "fem", kg),
             Step("rim: the lattice's C_p/d^8 potential, its stand-off and epsilon rule",
                  "fem", pot)]
    lat = json.loads(json.dumps(punch))
    lat["model"] = "lattice"
    lat["rim"]["model"] = "auto"
    for k in ("fem",):
        lat.pop(k, None)
    for s in resolutions:
        name = "lattice (s = 1)" if s == 1 else f"lattice resolution s = {s}"
        steps.append(Step(name, "lattice", scaled(lat, s)))
    return steps


def budget_table(values: list[dict]) -> dict:
    """Per step and measure: the value, the change from the previous step and what
    remains to the last, each over |m_0| (degrees for angles); and the check that
    the changes add up to the total."""
    kinds = {name: kind for name, _, kind in MEASURES}
    first, last = values[0], values[-1]

    def norm(name, d):
        if d is None:
            return None
        if kinds[name] == "angle":
            return d
        m0 = first[name]
        return d / abs(m0) if m0 else None

    def sub(a, b):
        return None if a is None or b is None else a - b

    steps = []
    for i, v in enumerate(values):
        prev = values[i - 1] if i else v
        steps.append(dict(
            changes={n: norm(n, sub(v[n], prev[n])) for n in kinds},
            remaining={n: norm(n, sub(last[n], v[n])) for n in kinds}))
    total = {n: norm(n, sub(last[n], first[n])) for n in kinds}
    residual = {}
    for n in kinds:
        parts = [s["changes"][n] for s in steps]
        residual[n] = None if total[n] is None or any(p is None for p in parts) else \
            float(sum(parts) - total[n])
    return dict(steps=steps, total=total, residual=residual)


def _run_points(steps, runs: Path, executor, progress):
    from compare.scene.sweep import point_hash, run_sweep

    points = [({"step": st.name}, validate_scene(st.doc)) for st in steps]
    sweep = dict(base="budget", set={}, grid={}, keys=["step"], points=points)
    run_sweep(sweep, runs, executor, progress)
    out = []
    for _, scene in points:
        path = runs / point_hash(scene) / "result.json"
        out.append(json.loads(path.read_text()) if path.exists() else {})
    return out


def order_of_convergence(s: list, d: list) -> dict:
    """Observed order p of |d(s)| ~ C s^-p by a least-squares line in log-log,
    with the finest |d| (None with fewer than two nonzero points)."""
    pts = [(si, abs(di)) for si, di in zip(s, d, strict=True) if di is not None and di != 0]
    if len(pts) < 2:
        return dict(order=None, finest=pts[-1][1] if pts else None)
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    slope = np.polyfit(x, y, 1)[0]
    return dict(order=float(-slope), finest=float(pts[-1][1]))


def run_budget(scene: Scene, out: Path, executor, quick: bool = False, progress=None,
               push_radius: float = MATCHED_PUSH_RADIUS) -> dict:
    """Solve every step (or reuse it) under ``OUT/runs`` and write budget.json,
    budget.md and budget.png.

    ``quick``: lattice resolutions s = 1, 2 and a coarse plate (mesh 4 a).
    """
    resolutions = (1, 2) if quick else (1, 2, 3, 4, 5, 6)
    steps = budget_steps(scene, resolutions, 4.0 if quick else None, push_radius)
    out = Path(out)
    results = _run_points(steps, out / "runs", executor, progress)
    values = [dimensionless(r) for r in results]
    table = budget_table(values)
    plate = values[3]  # the plate at matched physics
    lattices = [(st, v) for st, v in zip(steps, values, strict=True) if st.what == "lattice"]
    s = list(resolutions)
    convergence = {}
    for name, _, kind in MEASURES:
        d = [None if v[name] is None or plate[name] is None else
             (v[name] - plate[name]) if kind == "angle" else
             ((v[name] - plate[name]) / abs(plate[name]) if plate[name] else None)
             for _, v in lattices]
        convergence[name] = dict(order_of_convergence(s, d), differences=d)
    counts = [r.get("lifted_regions") for r in results]
    summary = dict(
        scene=scene.model_dump(), quick=quick,
        same_state=len(set(counts)) == 1,
        state_changes=[dict(step=st.name, lifted_regions=[a, b],
                            penalty_start=st.doc.get("fem", {}).get("start") == "penalty")
                       for st, a, b in zip(steps[1:], counts[:-1], counts[1:], strict=True)
                       if a != b],
        steps=[dict(name=st.name, model=st.what, converged=r.get("converged"),
                    lifted_regions=r.get("lifted_regions"), values=v, **t)
               for st, r, v, t in zip(steps, results, values, table["steps"], strict=True)],
        total=table["total"], residual=table["residual"],
        lattice_vs_matched_plate=dict(resolutions=s, measures=convergence),
    )
    summary = json_ready(summary)
    out.mkdir(parents=True, exist_ok=True)
    (out / "budget.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    (out / "budget.md").write_text(_report(summary))
    _plot(out / "budget.png", summary)
    return summary


def _report(b: dict) -> str:
    names = [n for n, _, _ in MEASURES]
    lines = ["# Difference budget: the plate at its defaults to the lattice", "",
             "Each cell: the step's change (m_step − m_previous)/|m_plate defaults| "
             "(degrees for the apertures). The changes add up to the total; `remaining` "
             "is what the later steps still have to explain.", "",
             row(["step", "converged", "lifted regions", *names]),
             row(["---"] * (len(names) + 3))]
    for st in b["steps"]:
        lines.append(row([st["name"], st["converged"], st["lifted_regions"],
                          *(fmt(st["changes"][n], 3) for n in names)]))
    lines.append(row(["**total**", "", "", *(fmt(b["total"][n], 3) for n in names)]))
    lines.append(row(["sum check (residual)", "", "",
                      *(fmt(b["residual"][n], 2) for n in names)]))
    if not b["same_state"]:
        lines += ["", "**The steps do not all end in the same state** (the number of lifted "
                  "regions differs, column 3): a change across such a step compares two "
                  "different minima, not one modelling choice. Steps that change it:", ""]
        lines += [f"- {c['step']}: {c['lifted_regions'][0]} → {c['lifted_regions'][1]} "
                  "lifted regions" + (" (started from the previous step's penalty plate, "
                                      "`fem.start = \"penalty\"`, and still a different "
                                      "state)" if c["penalty_start"] else "")
                  for c in b["state_changes"]]
    lines += ["", "## Values", "", row(["step", *names]), row(["---"] * (len(names) + 1))]
    for st in b["steps"]:
        lines.append(row([st["name"], *(fmt(st["values"][n], 4) for n in names)]))
    conv = b["lattice_vs_matched_plate"]
    lines += ["", "## Lattice against the plate at matched physics, by resolution", "",
              f"Resolutions s = {conv['resolutions']}; d(s) = (lattice − plate)/|plate| "
              "(degrees for apertures); the order p of |d| ~ s^−p.", "",
              row(["measure", "d at each s", "order p", "|d| at the finest s"]),
              row(["---"] * 4)]
    for n in names:
        c = conv["measures"][n]
        lines.append(row([n, ", ".join(fmt(x, 3) for x in c["differences"]),
                          fmt(c["order"], 2), fmt(c["finest"], 3)]))
    return "\n".join(lines) + "\n\n![budget](budget.png)\n"


def _plot(path: Path, b: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    conv = b["lattice_vs_matched_plate"]
    fig, ax = plt.subplots(figsize=(7.5, 4.5), layout="constrained")
    for n, c in conv["measures"].items():
        d = [abs(x) if x is not None else np.nan for x in c["differences"]]
        if np.isfinite(d).sum() >= 2 and not n.endswith("_deg"):
            ax.loglog(conv["resolutions"], d, "o-", ms=3, label=n)
    ax.set_xlabel("lattice resolution s (h/a = s h/a at s = 1)")
    ax.set_ylabel("|lattice − plate| / |plate| at matched physics")
    ax.set_title("does the lattice meet the plate as it is refined?")
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))
    fig.savefig(path, dpi=120)
    plt.close(fig)
