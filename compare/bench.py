"""``dcone bench``: work-precision of the lattice minimisers on one scene.

For each method (Newton, scipy L-BFGS, the paper's nonlinear CG and, with the
``bench`` extra, LAMMPS' ``cg``, ``hftn`` and ``fire`` on the same lattice
model, :mod:`compare.peer`) and each force tolerance, the wall time,
iterations and evaluations, and the error of the energy and of the
sector-band and rim-region integrals against the tightest Newton solve (the
reference; its own precision is its ||F||). A run counts as converged only at
a minimum: ||F||_inf <= gtol *and* no negative Hessian eigenvalue on the free
dofs (:func:`lattice.dcone.hessian_lowest_eigenvalues`, computed for every run,
ours and LAMMPS'). Failed or unconverged runs are listed, not dropped. BLAS/MKL
threads are pinned to 1 by the caller's environment (the Makefile) for timing.

Every run solves one problem: the reference's calibrated rim strength C_p; our
methods run the full solver (centre height adjusted to the measured epsilon),
LAMMPS holds the centre at the reference's final height (the problem of the
reference's last pass) from the same developable start.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from compare.config import load_scene
from compare.output import provenance
from compare.run import json_ready, run_scene

QUICK = dict(preset="small", overrides=["sheet.size=12", "rim.radius=8.0"],
             tolerances=[1e-3, 1e-5],
             maxiter={"newton": 500, "lbfgs": 2000, "cg": 2000, "lammps": 5000})
FULL = dict(preset="paper", overrides=[], tolerances=[1e-4, 1e-6, 1e-8],
            maxiter={"newton": 500, "lbfgs": 50000, "cg": 50000, "lammps": 50000})
LAMMPS_STYLES = ("cg", "hftn", "fire")
MIN_EIGENVALUE = -1e-8  # k: below this the configuration is a saddle


def _energy_of(scene, result):
    import lattice
    from lattice.dcone import DconeEnergy

    lat = lattice.hexagon(int(scene.sheet.size), scene.sheet.spacing)
    p = result["parameters"]
    energy = DconeEnergy(lat, R=p["R"], C_p=p["C_p"], k=p["k"], J=p["J"], a=p["a"])
    return lat, energy


def _measures(lat, x, R, epsilon):
    from compare.measures import dcone_measures

    c = dcone_measures(lat.points, x, lat.triangles, R, epsilon)["curvature"]
    return c["sector_band"]["int_K"], c["rim_region"]["int_K"]


def _at_minimum(energy, x):
    from lattice.dcone import hessian_lowest_eigenvalues

    ev = hessian_lowest_eigenvalues(energy, x)
    return [float(v) for v in ev], bool(ev[0] >= MIN_EIGENVALUE)


def _solve(plan, method, gtol, C_p=None):
    over = [*plan["overrides"], f"solver.method={method}", f"solver.gtol={gtol}",
            f"solver.maxiter={plan['maxiter'][method]}"]
    if C_p is not None:  # the reference's calibrated rim: every run solves one problem
        over.append(f"rim.strength={C_p!r}")
    scene = load_scene(preset=plan["preset"], overrides=over)
    t0 = time.perf_counter()
    try:
        result, surface = run_scene(scene)
    except Exception as exc:  # noqa: BLE001 - recorded, not dropped
        return dict(method=method, gtol=gtol, failed=repr(exc)), None
    wall = time.perf_counter() - t0
    c = result["curvature"]
    lat, energy = _energy_of(scene, result)
    ev, minimum = _at_minimum(energy, surface["points"])
    # the solver's own time (as LAMMPS' minimise time): not the measures after it
    run = dict(method=method, gtol=gtol, wall_seconds=result["solver_seconds"], run_seconds=wall,
               converged=bool(result["converged"] and minimum), at_minimum=minimum,
               hessian_lowest_eigenvalues=ev, iterations=result["iterations"],
               function_evaluations=result["function_evaluations"],
               hessian_evaluations=result["hessian_evaluations"],
               force_norm_inf=result["force_norm_inf"], energy=result["energy"]["total"],
               sector_int_K=c["sector_band"]["int_K"], rim_int_K=c["rim_region"]["int_K"],
               message=result["message"], C_p=result["parameters"]["C_p"])
    return run, (scene, result, lat, energy, surface["points"])


def _solve_lammps(plan, style, gtol, ref):
    """One LAMMPS minimisation from our developable start, centre held at the reference's."""
    from compare.peer import lammps_minimize
    from lattice.dcone import developable_start

    scene, result, lat, energy, _ = ref
    p = result["parameters"]
    st = scene.start
    x0 = developable_start(lat, p["R"], scene.push.deflection, result["z_contact"],
                           st.fold_angle, st.half_width, st.noise, scene.seed)
    x0[lat.centre] = (0.0, 0.0, result["z_centre"])
    name = f"lammps-{style}"
    try:
        # LAMMPS stops on the 2-norm of the force vector: <= gtol implies ||F||_inf <= gtol
        r = lammps_minimize(lat, x0, k=p["k"], J=p["J"], R=p["R"], C_p=p["C_p"],
                            fixed=[lat.centre], style=style, ftol=gtol, etol=0.0,
                            maxiter=plan["maxiter"]["lammps"],
                            maxeval=10 * plan["maxiter"]["lammps"])
    except Exception as exc:  # noqa: BLE001 - recorded, not dropped
        return dict(method=name, gtol=gtol, failed=repr(exc))
    ev, minimum = _at_minimum(energy, r.positions)
    sector, rim = _measures(lat, r.positions, p["R"], result["epsilon"])
    return dict(method=name, gtol=gtol, wall_seconds=r.wall_seconds,
                converged=bool(r.force_norm_inf <= gtol and minimum), at_minimum=minimum,
                hessian_lowest_eigenvalues=ev, iterations=r.iterations,
                function_evaluations=r.evaluations, hessian_evaluations=0,
                force_norm_inf=r.force_norm_inf, energy=r.energy, sector_int_K=sector,
                rim_int_K=rim, message=f"LAMMPS: {r.stop}", C_p=p["C_p"])


def energy_check(ref) -> dict:
    """Both codes' energies of the reference configuration (must agree to round-off)."""
    from compare.peer import lammps_energy

    scene, result, lat, energy, x = ref
    p = result["parameters"]
    ours = float(sum(t.energy for t in energy.terms(x).values()))
    theirs = lammps_energy(lat, x, k=p["k"], J=p["J"], R=p["R"], C_p=p["C_p"])
    return dict(dcone=ours, lammps=theirs, relative_difference=abs(theirs - ours) / abs(ours))


def work_precision(out: Path, quick: bool = False, methods=("newton", "lbfgs", "cg"),
                   peers: bool | None = None) -> dict:
    """Run the work-precision study; write ``bench.json`` and ``work_precision.png``.

    ``peers``: also run LAMMPS (default: when :func:`compare.peer.lammps_available`).
    """
    from compare.peer import lammps_available

    plan = QUICK if quick else FULL
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ref, ref_state = _solve(plan, "newton", 1e-10)
    cp = ref.get("C_p")
    runs = [_solve(plan, m, g, cp)[0] for m in methods for g in plan["tolerances"]]
    if peers is None:
        peers = lammps_available()
    check = None
    if peers and ref_state is not None:
        check = energy_check(ref_state)
        runs += [_solve_lammps(plan, s, g, ref_state) for s in LAMMPS_STYLES
                 for g in plan["tolerances"]]
    for r in runs:
        if "failed" in r or "failed" in ref:
            continue
        r["energy_error"] = abs(r["energy"] - ref["energy"]) / abs(ref["energy"])
        r["sector_error"] = abs(r["sector_int_K"] - ref["sector_int_K"]) / max(
            abs(ref["sector_int_K"]), 1e-300)
        r["rim_error"] = abs(r["rim_int_K"] - ref["rim_int_K"]) / max(abs(ref["rim_int_K"]),
                                                                     1e-300)
    summary = json_ready(dict(plan=plan, reference=ref, runs=runs, peers=bool(peers),
                              energy_check=check, provenance=provenance()))
    (out / "bench.json").write_text(json.dumps(summary, indent=2) + "\n")
    _plot(runs, out / "work_precision.png")
    return summary


def _plot(runs, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for method in dict.fromkeys(r["method"] for r in runs):
        rs = [r for r in runs if r["method"] == method and "energy_error" in r]
        if not rs:
            continue
        t = [r["wall_seconds"] for r in rs]
        for ax, key in zip(axes, ("energy_error", "rim_error"), strict=True):
            err = np.maximum([r[key] for r in rs], 1e-17)
            ax.loglog(t, err, "s--" if method.startswith("lammps") else "o-", label=method)
            for r, e in zip(rs, err, strict=True):
                if not r["converged"]:
                    ax.plot(r["wall_seconds"], e, "kx", ms=10)
    for ax, title in zip(axes, ("energy", "rim-region ∫K"), strict=True):
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel(f"relative error of the {title}")
        ax.legend(title="x: not converged")
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
