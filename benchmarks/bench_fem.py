"""FEM d-cone benchmark: the paper-equivalent scene per mesh size.

Wall time, Newton iterations, dofs and the band integrals per mesh size, and
their change against the finest mesh run (the mesh-converged reference is the
finest size given). Writes ``OUT/fem.json``.

    python benchmarks/bench_fem.py --out benchmarks/results [--sizes 6 4 3]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

KEYS = ("sector_band", "core", "rim_region", "edge_region")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    ap.add_argument("--sizes", type=float, nargs="+", default=[6.0, 4.0, 3.0])
    ap.add_argument("--preset", default="paper")
    args = ap.parse_args()
    from compare.config import load_scene
    from compare.output import provenance
    from compare.run import run_scene

    runs = []
    for size in args.sizes:
        scene = load_scene(preset=args.preset, model="fem", overrides=[f"fem.mesh_size={size}"])
        t0 = time.perf_counter()
        try:
            result, _ = run_scene(scene)
        except Exception as exc:  # noqa: BLE001 - a failed point is recorded, not dropped
            runs.append(dict(mesh_size=size, failed=repr(exc)))
            continue
        wall = time.perf_counter() - t0
        c = result.get("curvature", {})
        runs.append(dict(
            mesh_size=size, wall_seconds=wall, iterations=result["iterations"],
            dofs=result["counts"]["dofs"], vertices=result["counts"]["vertices"],
            converged=result["converged"], lifted_regions=result.get("lifted_regions"),
            push_force=result["push_force"], profile_slope_OP=result.get("profile_slope_OP"),
            bands={k: c[k] for k in KEYS if k in c}))
        print(f"size {size}: {wall:.1f} s, {result['iterations']} it, "
              f"{result['counts']['dofs']} dofs, F = {result['push_force']:.5g}", flush=True)
    ok = [r for r in runs if "failed" not in r and r["converged"]]
    if ok:
        ref = ok[-1]
        for r in ok:
            r["rel_change_vs_finest"] = {
                k: {q: abs(r["bands"][k][q] / ref["bands"][k][q] - 1) for q in r["bands"][k]}
                for k in r["bands"]}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fem.json").write_text(json.dumps(dict(runs=runs, provenance=provenance()),
                                                  indent=2) + "\n")


if __name__ == "__main__":
    main()
