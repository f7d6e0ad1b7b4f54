"""The adaptive plate against its own mesh-converged reference.

Per case (the paper scene, and the paper's geometry at h/R = 1e-3 and 1e-4):

1. the default solve (``dcone run --model fem``: adaptive, ``fem.tolerance`` =
   0.02), timed inside the process (solve and measures, not the start-up);
2. optionally (``--fixed``) the fixed mesh of the same size that the earlier
   default used (``fem.refinement = fixed``, mesh 3), timed alike;
3. the reference: the same adaptive ladder continued to ``--levels`` levels
   with a tolerance no level meets, every level's stopping quantities
   (energy, push force, sector / core / rim-region int K and int |K|) kept.
   Each quantity's limit and observed order are Richardson's
   (:func:`compare.studies.bench.richardson`) on the three finest levels with
   the effective size N^(-1/2) (N dofs), its floor the difference to the limit
   of the three before.

The default's errors against the limits (relative to each quantity's scale:
its own size, a region's int |K| for its int K) and its own estimated errors
are written side by side: the estimate is honest when it is not below the
true error.

    python benchmarks/bench_adaptive.py --out DIR [--cases paper thin3 thin4]
        [--levels 5] [--symmetry none|mirror] [--fixed]

Writes ``OUT/adaptive.json`` (machine and versions included).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from importlib import metadata
from pathlib import Path

os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

CASES = {
    "paper": [],  # h = 0.102: h/R = 2.7e-3
    "thin3": ["sheet.thickness=0.038"],  # h/R = 1.0e-3
    "thin4": ["sheet.thickness=0.0038"],  # h/R = 1.0e-4
}


def solve(sets):
    """``run_fem`` of the paper preset with ``sets``; (result, seconds)."""
    from compare.scene.config import load_scene
    from compare.scene.run import run_fem

    scene = load_scene(preset="paper", model="fem", overrides=sets)
    t0 = time.perf_counter()
    result, _ = run_fem(scene)
    return result, time.perf_counter() - t0


def reference_limits(levels):
    """Richardson limit, order (in N^(-1/2)) and floor of every quantity."""
    from compare.studies.bench import richardson

    h = [lv["dofs"] ** -0.5 for lv in levels]
    out = {}
    for name, (_, scale) in levels[-1]["quantities"].items():
        q = [lv["quantities"][name][0] for lv in levels]
        limit, order = richardson(q, h)
        before, _ = richardson(q[:-1], h[:-1])
        out[name] = dict(values=q, scale=scale, limit=limit, order=order,
                         floor=None if limit is None or before is None
                         else abs(limit - before) / scale,
                         finest_change=abs(q[-1] - q[-2]) / scale)
    return out


def errors_against(result, limits):
    """The run's quantities against the reference: true and estimated errors."""
    ad = result.get("adaptivity")
    final = ad["levels"][-1]["quantities"] if ad else None
    out = {}
    for name, ref in limits.items():
        target = ref["limit"] if ref["limit"] is not None else ref["values"][-1]
        value = final[name][0] if final else None
        out[name] = dict(value=value,
                         error=None if value is None else abs(value - target) / ref["scale"],
                         estimated=ad["errors"].get(name, {}).get("error") if ad else None)
    return out


def run_case(name, args):
    sym = [f"fem.symmetry={args.symmetry}"]
    sets = CASES[name] + sym
    default, t_default = solve(sets)
    print(name, "default", round(t_default, 1), default["adaptivity"]["summary"], flush=True)
    fixed = None
    if args.fixed:
        f, t_fixed = solve(sets + ["fem.refinement=fixed", "fem.mesh_size=3.0"])
        fixed = dict(seconds=t_fixed, dofs=f["counts"]["dofs"], converged=f["converged"],
                     quantities=f["level_quantities"])
        print(name, "fixed", round(t_fixed, 1), flush=True)
    ref, t_ref = solve(sets + ["fem.tolerance=1e-9", f"fem.max_levels={args.levels}"])
    levels = ref["adaptivity"]["levels"]
    limits = reference_limits(levels)
    print(name, "reference", round(t_ref, 1), [lv["dofs"] for lv in levels], flush=True)
    doc = dict(case=name, sets=sets, default=dict(
        seconds=t_default, converged=default["converged"], message=default["message"],
        summary=default["adaptivity"]["summary"],
        dofs=default["counts"]["dofs"], levels=len(default["adaptivity"]["levels"]),
        errors=errors_against(default, limits)),
        reference=dict(seconds=t_ref, converged=ref["converged"], message=ref["message"],
                       levels=[dict(level=lv["level"], dofs=lv["dofs"], seconds=lv["seconds"],
                                    min_size=lv["min_size"]) for lv in levels],
                       limits=limits))
    if fixed is not None:
        fixed["errors"] = {}
        for q, ref_q in limits.items():
            lim = ref_q["limit"] if ref_q["limit"] is not None else ref_q["values"][-1]
            fixed["errors"][q] = abs(fixed["quantities"][q][0] - lim) / ref_q["scale"]
        doc["fixed"] = fixed
    return doc


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--cases", nargs="+", default=["paper"], choices=sorted(CASES))
    ap.add_argument("--levels", type=int, default=5, help="reference levels after the first")
    ap.add_argument("--symmetry", default="none", choices=["none", "mirror"])
    ap.add_argument("--fixed", action="store_true", help="also the fixed mesh-3 solve")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    versions = {p: metadata.version(p) for p in ("numpy", "scipy", "scikit-fem", "gmsh")}
    cases = []
    for c in args.cases:
        cases.append(run_case(c, args))
        # after every case: a long thin case that fails leaves the ones before it
        doc = dict(benchmark="adaptive", command="python benchmarks/bench_adaptive.py " +
                   " ".join(["--cases", *args.cases, "--levels", str(args.levels),
                             "--symmetry", args.symmetry] + (["--fixed"] if args.fixed else [])),
                   cases=cases,
                   machine=dict(machine=platform.machine(), cpu_count=os.cpu_count(),
                                processor=platform.processor(),
                                python=platform.python_version()),
                   threads=os.environ.get("MKL_NUM_THREADS"), versions=versions,
                   time=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
        tmp = args.out / ".adaptive.json.tmp"
        tmp.write_text(json.dumps(doc, indent=2) + "\n")
        tmp.replace(args.out / "adaptive.json")


if __name__ == "__main__":
    main()
