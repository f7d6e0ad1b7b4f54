"""``dcone bench``: work-precision of the lattice minimisers on one scene.

For each method (Newton with single-precision factorisations -- the default,
``solver.factor_precision`` -- and with double-precision ones,
``newton-double``; scipy L-BFGS; the paper's nonlinear CG and, with the
``bench`` extra, LAMMPS' ``cg``, ``hftn`` and ``fire`` on the same lattice
model, :mod:`compare.studies.peer`) and each force tolerance, the wall time,
iterations and evaluations, and the error of the energy and of the
sector-band and rim-region integrals against the tightest Newton solve (the
reference, in double precision; its own precision is its ||F||). A run counts as converged only at
a minimum: ||F||_inf <= gtol *and* no negative Hessian eigenvalue on the free
dofs (:func:`lattice.dcone.hessian_lowest_eigenvalues`, computed for every run,
ours and LAMMPS'). Failed or unconverged runs are listed, not dropped. BLAS/MKL
threads are pinned to 1 by the caller's environment (the Makefile) for timing.

The FEM half (:func:`plate_work_precision`): the verification plates of radius
R = 1 (D = 1, nu = 0.3) on a ladder of mesh sizes with ratio sqrt(2), for each
element (P3 x Morley, P2 x Morley) — linear, clamped and simply supported,
under a centre point force and a uniform pressure (closed forms, Timoshenko &
Woinowsky-Krieger), and large deflection (h/R = 0.01, clamped, immovable) under
q = 1 and F = 1 against the independent axisymmetric FvK solution
(:mod:`fem.axisymmetric`). Per run the wall time (plate set-up and Newton; the
mesh excluded), dofs, iterations, the centre deflection w0 and the energy; per
case and element the Richardson-extrapolated w0 from the three finest meshes
(w_i = w_R + C h_i^p solved for w_R, C, p with h_i = sqrt(area / triangles)),
its own precision (the floor: |w_R − w_R'|, w_R' from the three meshes before)
and the observed orders against the independent reference.

The supported-edge half (:func:`plate_peer_precision`): the clamped, in-plane
immovable FvK disks under a pressure and a point force, dcone's Argyris plates
and, with the ``ngsolve`` extra, NGSolve's HHJ plate
(:func:`compare.studies.peer.ngsolve_plate`) on the same disks, each code's
process time to 1e-3 and 1e-4 in w0. ``dcone bench`` and
``benchmarks/bench_plates.py --peer`` both run it through
:func:`plate_peer_record`. A peer that does not run (LAMMPS, NGSolve) is said
so, with the reason and the install command (``peers_skipped``,
``plate_peers_skipped``; :data:`LAMMPS_SKIPPED`, :data:`NGSOLVE_SKIPPED`).

Every run solves one problem: the reference's calibrated rim strength C_p; our
methods run the full solver (centre height adjusted to the measured epsilon),
LAMMPS holds the centre at the reference's final height (the problem of the
reference's last pass) from the same developable start.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np

from compare.scene.config import load_scene
from compare.scene.output import atomic_write_text, package_versions, provenance
from compare.scene.report import json_ready
from compare.scene.run import run_scene

QUICK = dict(preset="small", overrides=["sheet.size=12", "rim.radius=8.0"],
             tolerances=[1e-3, 1e-5],
             maxiter={"newton": 500, "lbfgs": 2000, "cg": 2000, "lammps": 5000})
# the caps of the documented paper-size run (docs/benchmarks.md): at 20,000
# iterations per pass L-BFGS, CG and LAMMPS' cg are 2-8 min from 1e-8 already
FULL = dict(preset="paper", overrides=[], tolerances=[1e-4, 1e-6, 1e-8],
            maxiter={"newton": 500, "lbfgs": 20000, "cg": 20000, "lammps": 20000})
LAMMPS_STYLES = ("cg", "hftn", "fire")
# why a peer did not run: in bench.json (peers_skipped, plate_peers_skipped) and report.md
LAMMPS_SKIPPED = {
    "off": "LAMMPS skipped: not requested (--no-peers).",
    "missing": "LAMMPS skipped: the bench extra is not installed "
               "(pip install 'dcone[bench]').",
    "reference": "LAMMPS skipped: the reference solve failed.",
}
NGSOLVE_SKIPPED = {
    "off": "NGSolve skipped: not requested (--no-plate-peers); "
           "dcone alone on the supported-edge plates.",
    "missing": "NGSolve skipped: the ngsolve extra is not installed "
               "(pip install 'dcone[ngsolve]'); dcone alone on the supported-edge plates.",
}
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


def _at_minimum(eigenvalues):
    ev = [float(v) for v in eigenvalues]
    return ev, bool(ev[0] >= MIN_EIGENVALUE)


def _solve(plan, method, gtol, C_p=None, energy=None):
    """One of our runs; ``energy`` (the lattice's, reused) checks the minimum
    where the solver did not (only Newton computes its lowest eigenvalues)."""
    from lattice.dcone import hessian_lowest_eigenvalues

    # "newton-double": the Newton solver with double-precision factorisations
    base, _, precision = method.partition("-")
    over = [*plan["overrides"], f"solver.method={base}", f"solver.gtol={gtol}",
            f"solver.maxiter={plan['maxiter'][base]}"]
    if precision:
        over.append(f"solver.factor_precision={precision}")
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
    ev = result["hessian_lowest_eigenvalues"]
    if ev is None:
        ev = hessian_lowest_eigenvalues(energy or _energy_of(scene, result)[1],
                                        surface["points"])
    ev, minimum = _at_minimum(ev)
    # the solver's own time (as LAMMPS' minimise time): not the measures after it
    run = dict(method=method, gtol=gtol, wall_seconds=result["solver_seconds"], run_seconds=wall,
               converged=bool(result["converged"] and minimum), at_minimum=minimum,
               hessian_lowest_eigenvalues=ev, iterations=result["iterations"],
               function_evaluations=result["function_evaluations"],
               hessian_evaluations=result["hessian_evaluations"],
               force_norm_inf=result["force_norm_inf"], energy=result["energy"]["total"],
               sector_int_K=c["sector_band"]["int_K"], rim_int_K=c["rim_region"]["int_K"],
               message=result["message"], C_p=result["parameters"]["C_p"])
    return run, (scene, result, surface["points"])


def _lammps_start(ref):
    """Our developable start with the centre at the reference's final height."""
    from lattice.dcone import developable_start

    scene, result, lat = ref["scene"], ref["result"], ref["lattice"]
    st = scene.start
    x0 = developable_start(lat, result["parameters"]["R"], scene.push.deflection,
                           result["z_contact"], st.fold_angle, scene.start_half_width(),
                           st.noise, scene.seed)
    x0[lat.centre] = (0.0, 0.0, result["z_centre"])
    return x0


def _solve_lammps(plan, style, gtol, ref):
    """One LAMMPS minimisation from ``ref["start"]``, the centre held there."""
    from compare.studies.peer import lammps_minimize
    from lattice.dcone import hessian_lowest_eigenvalues

    result, lat, energy = ref["result"], ref["lattice"], ref["energy"]
    p = result["parameters"]
    name = f"lammps-{style}"
    try:
        # LAMMPS stops on the 2-norm of the force vector: <= gtol implies ||F||_inf <= gtol
        r = lammps_minimize(lat, ref["start"], k=p["k"], J=p["J"], R=p["R"], C_p=p["C_p"],
                            fixed=[lat.centre], style=style, ftol=gtol, etol=0.0,
                            maxiter=plan["maxiter"]["lammps"],
                            maxeval=10 * plan["maxiter"]["lammps"])
    except Exception as exc:  # noqa: BLE001 - recorded, not dropped
        return dict(method=name, gtol=gtol, failed=repr(exc))
    ev, minimum = _at_minimum(hessian_lowest_eigenvalues(energy, r.positions))
    sector, rim = _measures(lat, r.positions, p["R"], result["epsilon"])
    return dict(method=name, gtol=gtol, wall_seconds=r.wall_seconds,
                converged=bool(r.force_norm_inf <= gtol and minimum), at_minimum=minimum,
                hessian_lowest_eigenvalues=ev, iterations=r.iterations,
                function_evaluations=r.evaluations, hessian_evaluations=0,
                force_norm_inf=r.force_norm_inf, energy=r.energy, sector_int_K=sector,
                rim_int_K=rim, message=f"LAMMPS: {r.stop}", C_p=p["C_p"])


def energy_check(ref) -> dict:
    """Both codes' energies of the reference configuration (must agree to round-off)."""
    from compare.studies.peer import lammps_energy

    p, x = ref["result"]["parameters"], ref["positions"]
    ours = float(sum(t.energy for t in ref["energy"].terms(x).values()))
    theirs = lammps_energy(ref["lattice"], x, k=p["k"], J=p["J"], R=p["R"], C_p=p["C_p"])
    return dict(dcone=ours, lammps=theirs, relative_difference=abs(theirs - ours) / abs(ours))


def work_precision(out: Path, quick: bool = False,
                   methods=("newton", "newton-double", "lbfgs", "cg"),
                   peers: bool | None = None) -> dict:
    """Run the work-precision study; write ``bench.json`` and ``work_precision.png``.

    ``peers``: also run LAMMPS (default: when :func:`compare.studies.peer.lammps_available`);
    ``peers_skipped`` says why it did not (:data:`LAMMPS_SKIPPED`), or is None.
    """
    plan = QUICK if quick else FULL
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # the reference in double precision: not one of the single-precision runs' own
    ref, solved = _solve(plan, "newton-double", 1e-10)
    state = energy = None
    if solved is not None:
        # one lattice and energy (the reference's C_p) for every run's minimum check
        scene, result, positions = solved
        lat, energy = _energy_of(scene, result)
        state = dict(scene=scene, result=result, positions=positions, lattice=lat,
                     energy=energy)
    runs = [_solve(plan, m, g, ref.get("C_p"), energy)[0]
            for m in methods for g in plan["tolerances"]]
    skipped = _lammps_skipped(peers, state)
    if peers is None:
        peers = skipped != LAMMPS_SKIPPED["missing"]
    check = None
    if peers and state is not None:
        check = energy_check(state)
        state["start"] = _lammps_start(state)
        runs += [_solve_lammps(plan, s, g, state) for s in LAMMPS_STYLES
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
                              peers_skipped=skipped, energy_check=check,
                              provenance=provenance()))
    atomic_write_text(out / "bench.json", json.dumps(summary, indent=2) + "\n")
    _plot(runs, out / "work_precision.png")
    return summary


def _lammps_skipped(peers, state):
    """Why LAMMPS does not run (:data:`LAMMPS_SKIPPED`), or None when it does."""
    from compare.studies.peer import lammps_available

    if peers is False:
        return LAMMPS_SKIPPED["off"]
    if peers is None and not lammps_available():
        return LAMMPS_SKIPPED["missing"]
    return LAMMPS_SKIPPED["reference"] if state is None else None


PLATE_R, PLATE_D, PLATE_NU = 1.0, 1.0, 0.3  # radius, bending modulus, Poisson
H_PLATE = 0.01
Y_LARGE = 12 * (1 - PLATE_NU**2) * PLATE_D / H_PLATE**2
PLATE_SIZES = [round(0.2 / 2 ** (k / 2), 4) for k in range(7)]  # 0.2 ... 0.025, ratio sqrt 2
PLATE_SIZES_QUICK = PLATE_SIZES[:4]  # 0.2 ... 0.0707: Richardson and its floor
PLATE_ELEMENTS = ["p3-morley", "p2-morley"]


def plate_cases():
    """name -> (PlateModel kwargs, independent reference w0, kind)."""
    from fem.axisymmetric import centre_deflection

    R, D, nu = PLATE_R, PLATE_D, PLATE_NU
    lin = dict(young_2d=1e-6, poisson=nu, bending=D, edge_inplane="immovable")
    big = dict(young_2d=Y_LARGE, poisson=nu, bending=D, edge_inplane="immovable",
               edge_bending="clamped")
    ss = "simply_supported"
    return {
        "linear clamped, point force": (
            dict(lin, edge_bending="clamped", force=1.0), R**2 / (16 * math.pi * D),
            "closed form"),
        "linear simply supported, point force": (
            dict(lin, edge_bending=ss, force=1.0),
            R**2 * (3 + nu) / (16 * math.pi * D * (1 + nu)), "closed form"),
        "linear clamped, pressure": (
            dict(lin, edge_bending="clamped", pressure=1.0), R**4 / (64 * D), "closed form"),
        "linear simply supported, pressure": (
            dict(lin, edge_bending=ss, pressure=1.0),
            R**4 * (5 + nu) / (64 * D * (1 + nu)), "closed form"),
        "large deflection clamped, pressure q = 1": (
            dict(big, pressure=1.0), centre_deflection(R, D, Y_LARGE, nu, q=1.0), "solve_bvp"),
        "large deflection clamped, point force F = 1": (
            dict(big, force=1.0), centre_deflection(R, D, Y_LARGE, nu, F=1.0), "solve_bvp"),
    }


def richardson(values, h):
    """Richardson extrapolation from the last three (value, mesh size) pairs.

    Solves w_i = w_R + C h_i^p for (w_R, C, p) on the last three points (any
    ratios of h); returns (w_R, p), or (None, None) when the differences are
    not monotone (no asymptotic regime) or p is outside (0.1, 8).
    """
    from scipy.optimize import brentq

    if len(values) < 3:
        return None, None
    (w1, w2, w3), (h1, h2, h3) = values[-3:], h[-3:]
    if (w1 - w2) * (w2 - w3) <= 0:
        return None, None
    target = (w1 - w2) / (w2 - w3)

    def gap(p):
        return (h1**p - h2**p) / (h2**p - h3**p) - target

    try:
        p = brentq(gap, 0.1, 8.0)
    except ValueError:
        return None, None
    c = (w2 - w3) / (h2**p - h3**p)
    return w3 - c * h3**p, p


def plate_work_precision(sizes=None, elements=None) -> list:
    """Every plate case x element x mesh size (see the module docstring)."""
    from fem.mesh import sheet_mesh
    from fem.plate import FvKPlate, PlateModel, solve_plate

    sizes = list(PLATE_SIZES if sizes is None else sizes)
    elements = list(PLATE_ELEMENTS if elements is None else elements)
    meshes = {s: sheet_mesh("disk", PLATE_R, None, s, core_size=s / 4) for s in sizes}
    # the effective element size of the mesh gmsh made: sqrt(area / triangles)
    h_eff = [math.sqrt(math.pi * PLATE_R**2 / len(meshes[s].triangles)) for s in sizes]
    out = []
    for name, (kw, exact, kind) in plate_cases().items():
        for element in elements:
            runs = []
            for s, h in zip(sizes, h_eff, strict=True):
                model = PlateModel(**kw, element=element)
                t0 = time.perf_counter()
                plate = FvKPlate(meshes[s], model)
                res = solve_plate(meshes[s], model, plate=plate)
                wall = time.perf_counter() - t0
                runs.append(dict(mesh_size=s, h_effective=h,
                                 dofs=int(plate.N), iterations=int(res.nit),
                                 wall_seconds=wall, converged=bool(res.success),
                                 w0=res.centre_deflection, energy=res.energy["total"],
                                 message=res.message))
            w = [r["w0"] for r in runs]
            ref, order = richardson(w, h_eff)
            prev, _ = richardson(w[:-1], h_eff[:-1])
            floor = abs(ref - prev) / abs(ref) if ref is not None and prev is not None else None
            for r in runs:
                r["error_reference"] = abs(r["w0"] / exact - 1)
                r["error_richardson"] = abs(r["w0"] / ref - 1) if ref is not None else None
            orders = [math.log(abs(a["w0"] - exact) / abs(b["w0"] - exact)) / math.log(ha / hb)
                      for a, b, ha, hb in zip(runs, runs[1:], h_eff, h_eff[1:], strict=False)
                      if abs(b["w0"] - exact) > 0 and abs(a["w0"] - exact) > 0]
            out.append(dict(case=name, element=element, reference=exact, reference_kind=kind,
                            richardson=ref, richardson_order=order, richardson_floor=floor,
                            richardson_vs_reference=abs(ref / exact - 1) if ref else None,
                            orders_vs_reference=orders, runs=runs))
    return out


# the supported-edge plates against NGSolve (:func:`plate_peer_precision`): clamped,
# in-plane immovable, h/R = 0.01, w0 = 1.43 h (q = 2) and 1.22 h (F = 1)
PEER_CASES = {"clamped FvK, pressure q = 2": dict(pressure=2.0),
              "clamped FvK, point force F = 1": dict(force=1.0)}
PEER_SIZES = [0.6, 0.5, 0.4, 0.3, 0.2, 0.14, 0.1]
PEER_SIZES_QUICK = [0.6, 0.4, 0.3, 0.2]  # dcone bench --quick
PEER_ELEMENTS = ["p3-argyris", "p4-argyris"]
PEER_TOLERANCES = (1e-3, 1e-4)
# NGSolve's disk: a core of radius 0.05 R at maxh / 8 about the point force (of
# the cores tried, 0.05 / 8, 0.1 / 4 and 0.2 / 4, the most accurate per second)
PEER_CORE = (0.05, 8.0)


def _timed_dcone(mesh, kw, element):
    """One dcone plate solve: set-up and Newton timed (process and wall), mesh excluded."""
    from fem.plate import FvKPlate, PlateModel, solve_plate

    model = PlateModel(young_2d=Y_LARGE, poisson=PLATE_NU, bending=PLATE_D,
                       edge_inplane="immovable", edge_bending="clamped", element=element, **kw)
    t0, c0 = time.perf_counter(), time.process_time()
    plate = FvKPlate(mesh, model)
    res = solve_plate(mesh, model, plate=plate)
    return dict(w0=res.centre_deflection, dofs=int(plate.N), free=int(len(plate.free)),
                iterations=int(res.nit), converged=bool(res.success),
                wall_seconds=time.perf_counter() - t0,
                process_seconds=time.process_time() - c0)


def _timed_ngsolve(size, kw):
    from compare.studies.peer import ngsolve_disk, ngsolve_plate

    core, ratio = PEER_CORE
    mesh = ngsolve_disk(PLATE_R, size, core * PLATE_R, size / ratio)
    return ngsolve_plate(mesh, young_2d=Y_LARGE, poisson=PLATE_NU, bending=PLATE_D,
                         pressure=kw.get("pressure", 0.0), force=kw.get("force", 0.0))


def time_to_tolerance(runs, tol):
    """Process seconds of the cheapest run from which on every finer run of the
    ladder has an error <= ``tol`` (None if the finest does not): a lucky
    crossing of an oscillating error does not count."""
    ok = [r["error"] <= tol for r in runs]
    good = [i for i in range(len(runs)) if all(ok[i:])]
    return min(runs[i]["process_seconds"] for i in good) if good else None


def plate_peer_precision(sizes=None, elements=None, peer: bool | None = None) -> dict:
    """dcone's Argyris plates against NGSolve's HHJ on the clamped FvK disks.

    ``peer``: run NGSolve (default: when
    :func:`compare.studies.peer.ngsolve_available`; True without it raises
    RuntimeError); without it dcone runs alone and ``skipped`` says why
    (:data:`NGSOLVE_SKIPPED`).

    For each case of :data:`PEER_CASES` and mesh size, dcone's runs (each
    element) and NGSolve's (:func:`compare.studies.peer.ngsolve_plate`, order 3)
    are interleaved, so that the machine's load falls on both alike; the error
    of w0 is against :func:`fem.axisymmetric.centre_deflection`. Per case:
    each code's process time to every tolerance of :data:`PEER_TOLERANCES`
    (:func:`time_to_tolerance`) and dcone's ratio to NGSolve.
    """
    from compare.studies.peer import ngsolve_available
    from fem.axisymmetric import centre_deflection
    from fem.mesh import sheet_mesh

    sizes = list(PEER_SIZES if sizes is None else sizes)
    elements = list(PEER_ELEMENTS if elements is None else elements)
    available = ngsolve_available()
    if peer and not available:
        raise RuntimeError("NGSolve is not installed (pip install 'dcone[ngsolve]')")
    skipped = (None if available else NGSOLVE_SKIPPED["missing"]) if peer is None else (
        None if peer else NGSOLVE_SKIPPED["off"])
    peer = skipped is None
    meshes = {s: sheet_mesh("disk", PLATE_R, None, s, core_size=s / 4) for s in sizes}
    # one untimed solve each first: imports, compiled kernels and caches warm
    _timed_dcone(meshes[sizes[0]], dict(force=1.0), elements[0])
    if peer:
        _timed_ngsolve(sizes[0], dict(force=1.0))
    cases = []
    for name, kw in PEER_CASES.items():
        ref = centre_deflection(PLATE_R, PLATE_D, Y_LARGE, PLATE_NU,
                                q=kw.get("pressure", 0.0), F=kw.get("force", 0.0))
        runs = {e: [] for e in elements} | ({"ngsolve-hhj3": []} if peer else {})
        for s in sizes:
            for e in elements:
                runs[e].append(dict(_timed_dcone(meshes[s], kw, e), mesh_size=s))
            if peer:
                runs["ngsolve-hhj3"].append(dict(_timed_ngsolve(s, kw), mesh_size=s))
        for rs in runs.values():
            for r in rs:
                r["error"] = abs(r["w0"] / ref - 1)
        times = {code: {f"{t:g}": time_to_tolerance(rs, t) for t in PEER_TOLERANCES}
                 for code, rs in runs.items()}
        ratios = {e: {t: (times[e][t] / times["ngsolve-hhj3"][t]
                          if peer and times[e][t] and times["ngsolve-hhj3"][t] else None)
                      for t in times[e]} for e in elements}
        cases.append(dict(case=name, reference=ref, w0_over_h=ref / H_PLATE, runs=runs,
                          seconds_to_tolerance=times, ratio_to_ngsolve=ratios))
    return dict(peer="ngsolve" if peer else None, skipped=skipped, cases=cases)


THREAD_VARIABLES = ("MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")


def _cpu() -> str | None:
    """The processor's model name (Linux), for the timings' record."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return None
    return next((ln.split(":", 1)[1].strip() for ln in lines if ln.startswith("model name")),
                None)


def plate_peer_record(sizes=None, elements=None, peer: bool | None = None) -> dict:
    """:func:`plate_peer_precision` with what its times need beside them: the
    sizes and elements, the peer's package versions, the processor, the thread
    variables and the provenance (``plates_peer.json``; ``plate_peer`` in
    ``bench.json``)."""
    sizes = list(PEER_SIZES if sizes is None else sizes)
    elements = list(PEER_ELEMENTS if elements is None else elements)
    study = plate_peer_precision(sizes, elements, peer)
    return json_ready(dict(sizes=sizes, elements=elements, **study, provenance=provenance(),
                           peer_packages=package_versions(("ngsolve", "netgen-mesher")), cpu=_cpu(),
                           threads={k: os.environ.get(k) for k in THREAD_VARIABLES}))


def _code_label(code: str) -> str:
    return "NGSolve HHJ 3" if code == "ngsolve-hhj3" else f"dcone {code}"


def _seconds(v) -> str:
    return "—" if v is None else f"{v:.2f}"


def peer_table_lines(study: dict) -> list[str]:
    """The supported-edge plates as a markdown table: per case and code the
    process seconds to each tolerance, the ratio to NGSolve, the finest error."""
    tols = [f"{t:g}" for t in PEER_TOLERANCES]
    shown = [f"{t:.0e}".replace("e-0", "e-") for t in PEER_TOLERANCES]
    lines = ["| case | code | " + " | ".join(f"seconds to {t}" for t in shown)
             + " | ratio to NGSolve (" + " / ".join(shown) + ") | finest error (free dofs) |",
             "|---" * (4 + len(tols)) + "|"]
    for c in study["cases"]:
        for i, (code, t) in enumerate(c["seconds_to_tolerance"].items()):
            ratio = c["ratio_to_ngsolve"].get(code)
            last = c["runs"][code][-1]
            lines.append(
                f"| {c['case'] if i == 0 else ''} | {_code_label(code)} | "
                + " | ".join(_seconds(t[tol]) for tol in tols) + " | "
                + (" / ".join(_seconds(ratio[tol]) for tol in tols) if ratio else "—")
                + f" | {last['error']:.1e} ({last['free']:,}) |")
    return lines


def peer_summary_lines(study: dict) -> list[str]:
    """One line per case and code: its process time to each tolerance, and the ratio."""
    lines = []
    for c in study["cases"]:
        for code, t in c["seconds_to_tolerance"].items():
            ratio = c["ratio_to_ngsolve"].get(code, {})
            parts = [f"{tol}: {'-' if v is None else f'{v:.2f} s'}"
                     + (f" ({ratio[tol]:.2f}x NGSolve)" if ratio.get(tol) else "")
                     for tol, v in t.items()]
            lines.append(f"{c['case']} [{code}]: " + ", ".join(parts))
    return lines


def plot_plates(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(dict.fromkeys(r["case"] for r in results))
    fig, axes = plt.subplots(2, 3, figsize=(15, 8))
    for ax, name in zip(axes.ravel(), names, strict=False):
        for r, colour in zip([x for x in results if x["case"] == name], ("C0", "C1"),
                             strict=False):
            t = [x["wall_seconds"] for x in r["runs"]]
            ax.loglog(t, [x["error_reference"] for x in r["runs"]], "o-", color=colour,
                      label=f"{r['element']} vs {r['reference_kind']}")
            if r["richardson"] is not None:
                ax.loglog(t, [max(x["error_richardson"], 1e-16) for x in r["runs"]], "x:",
                          color=colour, label=f"{r['element']} vs Richardson")
            if r["richardson_floor"]:
                ax.axhline(r["richardson_floor"], color=colour, ls="--", lw=0.8)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel("relative error of w0")
        ax.legend(fontsize=7, title="dashed: Richardson floor", title_fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plate_summary_lines(results) -> list[str]:
    """One line per case and element: finest error, dofs, time, Richardson."""
    lines = []
    for r in results:
        last = r["runs"][-1]
        rich = "not monotone" if r["richardson"] is None else (
            f"p = {r['richardson_order']:.2f}, vs reference {r['richardson_vs_reference']:.1e}, "
            f"floor {r['richardson_floor'] or float('nan'):.1e}")
        lines.append(f"{r['case']} [{r['element']}]: error {last['error_reference']:.2e} at "
                     f"{last['dofs']} dofs in {last['wall_seconds']:.2f} s; Richardson {rich}")
    return lines


def run_bench(out: Path, quick: bool = False, peers: bool | None = None,
              plate_peers: bool | None = None) -> dict:
    """``dcone bench``: the lattice work-precision, the plate work-precision and
    the supported-edge plates against NGSolve.

    Writes ``bench.json`` and ``work_precision.png`` (lattice, see
    :func:`work_precision`), ``plates.json`` and ``plates.png`` (plates, see
    :func:`plate_work_precision`; ``--quick``: the four coarsest sizes),
    ``plates_peer.json`` (:func:`plate_peer_record` on :data:`PEER_SIZES`,
    ``--quick`` :data:`PEER_SIZES_QUICK`; NGSolve when ``plate_peers``, default
    when installed) and ``report.md`` (all summarised). ``bench.json`` gains
    ``plate_peers`` (bool, did NGSolve run), ``plate_peers_skipped`` (why not,
    or null) and ``plate_peer`` (the record without its provenance). Returns
    the lattice summary with those and the plate results under ``plates``.
    """
    out = Path(out)
    summary = work_precision(out, quick=quick, peers=peers)
    sizes = PLATE_SIZES_QUICK if quick else PLATE_SIZES
    plates = plate_work_precision(sizes)
    atomic_write_text(out / "plates.json", json.dumps(json_ready(dict(
        sizes=sizes, results=plates, provenance=provenance())), indent=2) + "\n")
    plot_plates(plates, out / "plates.png")
    record = plate_peer_record(PEER_SIZES_QUICK if quick else PEER_SIZES, PEER_ELEMENTS,
                               plate_peers)
    atomic_write_text(out / "plates_peer.json", json.dumps(record, indent=2) + "\n")
    summary.update(plate_peers=record["peer"] is not None,
                   plate_peers_skipped=record["skipped"],
                   plate_peer={k: v for k, v in record.items() if k != "provenance"})
    atomic_write_text(out / "bench.json", json.dumps(summary, indent=2) + "\n")
    atomic_write_text(out / "report.md", _report(summary, plates))
    summary["plates"] = plates
    return summary


def _report(summary: dict, plates: list) -> str:
    ref = summary["reference"]
    lines = ["# dcone bench", "",
             f"Lattice: `{summary['plan']['preset']}` {' '.join(summary['plan']['overrides'])}; "
             f"reference Newton gtol 1e-10: energy {ref.get('energy', float('nan')):.12e}, "
             f"||F||inf {ref.get('force_norm_inf', float('nan')):.1e}.", ""]
    if summary.get("peers_skipped"):
        lines += [f"**{summary['peers_skipped']}**", ""]
    if summary.get("energy_check"):
        c = summary["energy_check"]
        lines += [f"Same configuration in both codes: dcone {c['dcone']:.15e}, LAMMPS "
                  f"{c['lammps']:.15e} (relative difference {c['relative_difference']:.1e}).", ""]
    lines += ["| method | gtol | wall (s) | iterations | ||F||inf | lowest eigenvalue | "
              "energy error | rim ∫K error | converged |", "|---|---|---|---|---|---|---|---|---|"]
    for r in summary["runs"]:
        if "failed" in r:
            lines.append(f"| {r['method']} | {r['gtol']:.0e} | failed: {r['failed']} |"
                         " | | | | | no |")
            continue
        lines.append(
            f"| {r['method']} | {r['gtol']:.0e} | {r['wall_seconds']:.2f} | {r['iterations']} | "
            f"{r['force_norm_inf']:.1e} | {r['hessian_lowest_eigenvalues'][0]:+.1e} | "
            f"{r.get('energy_error', float('nan')):.1e} | {r.get('rim_error', float('nan')):.1e}"
            f" | {'yes' if r['converged'] else 'no'} |")
    lines += ["", "![lattice work-precision](work_precision.png)", "", "## Plates", ""]
    lines += [f"- {line}" for line in plate_summary_lines(plates)]
    lines += ["", "![plate work-precision](plates.png)", ""]
    if summary.get("plate_peer"):
        lines += _peer_report(summary["plate_peer"])
    return "\n".join(lines)


def _peer_report(record: dict) -> list[str]:
    sizes = ", ".join(f"{s:g}" for s in record["sizes"])
    lines = ["## Supported-edge plates against NGSolve", "",
             "Clamped, in-plane immovable FvK disks (h/R = 0.01) under q = 2 and F = 1; "
             f"error of w0 against the axisymmetric FvK solution; mesh sizes {sizes}; "
             "process seconds to each tolerance (every finer run within it).", ""]
    if record["skipped"]:
        lines += [f"**{record['skipped']}**", ""]
    return lines + peer_table_lines(record) + [""]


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


FEM_DCONE_PANELS = [("energy", "energy"), ("push_force", "push force"),
                    ("sector_band.int_K", "sector band ∫K"),
                    ("sector_band.int_abs_K", "sector band ∫|K|"),
                    ("rim_region.int_K", "rim region ∫K")]


def _fem_dcone_value(run, key):
    if key in ("energy", "push_force"):
        return run[key]
    region, q = key.split(".")
    return run["bands"][region][q]


def fem_dcone_errors(datasets):
    """Errors of each ``bench_fem.py`` dataset against one reference per quantity.

    The reference of a quantity is the Richardson limit of the first dataset
    that has one (its floor beside it), else that dataset's finest value.
    Energy and force errors are relative; region integrals are in units of the
    reference dataset's finest int |K| of the region (int K is a cancellation).

    Parameters
    ----------
    datasets : list of dict
        ``fem.json`` contents (``runs``, ``richardson``, ``element``).

    Returns
    -------
    dict
        ``{key: dict(reference, floor, scale, series=[(element, wall, error), ...])}``
    """
    out = {}
    converged = [[r for r in d["runs"] if r.get("converged")] for d in datasets]
    for key, _ in FEM_DCONE_PANELS:
        ref = floor = None
        base = 0
        for i, d in enumerate(datasets):
            lim = d.get("richardson", {}).get(key)
            if lim and lim.get("richardson") is not None:
                ref, floor, base = lim["richardson"], lim.get("floor"), i
                break
        fin = converged[base][-1]  # the reference dataset's finest converged size
        if ref is None:
            ref = _fem_dcone_value(fin, key)
        scale = abs(ref) if key in ("energy", "push_force") else \
            abs(fin["bands"][key.split(".")[0]]["int_abs_K"])
        series = []
        for d, ok in zip(datasets, converged, strict=True):
            series.append((d.get("element", "?"), [r["wall_seconds"] for r in ok],
                           [abs(_fem_dcone_value(r, key) - ref) / scale for r in ok]))
        out[key] = dict(reference=ref, floor=floor, scale=scale, series=series)
    return out


def plot_fem_dcone(datasets, path):
    """Work-precision of the FEM d-cone: error against wall time per element."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    errs = fem_dcone_errors(datasets)
    fig, axes = plt.subplots(1, len(FEM_DCONE_PANELS), figsize=(4 * len(FEM_DCONE_PANELS), 3.6))
    for ax, (key, title) in zip(axes, FEM_DCONE_PANELS, strict=True):
        e = errs[key]
        for (element, t, err), colour in zip(e["series"], ("C0", "C1", "C2", "C3"),
                                             strict=False):
            keep = np.asarray(err) > 0  # the reference run itself, when it is one
            ax.loglog(np.asarray(t)[keep], np.asarray(err)[keep], "o-", color=colour,
                      label=element)
        ax.xaxis.set_minor_formatter(plt.NullFormatter())
        if e["floor"]:
            ax.axhline(e["floor"], color="k", ls="--", lw=0.8, label="reference floor")
        ax.set_title(f"{title} (reference: {'Richardson' if e['floor'] else 'finest'})",
                     fontsize=9)
        ax.set_xlabel("wall time of the ladder (s)")
        ax.set_ylabel("error" if key in ("energy", "push_force") else "error / ∫|K|")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
