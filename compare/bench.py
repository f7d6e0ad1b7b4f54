"""``dcone bench``: work-precision of the lattice minimisers on one scene.

For each method (Newton, scipy L-BFGS, the paper's nonlinear CG) and each force
tolerance, the wall time, iterations and evaluations, and the error of the
energy and of the sector-band and rim-region integrals against the tightest
Newton solve (the reference; its own precision is its ||F||). Failed or
unconverged runs are listed, not dropped. BLAS/MKL threads are pinned to 1 by
the caller's environment (the Makefile) for timing.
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
             tolerances=[1e-3, 1e-5], maxiter={"newton": 500, "lbfgs": 2000, "cg": 2000})
FULL = dict(preset="paper", overrides=[], tolerances=[1e-4, 1e-6, 1e-8],
            maxiter={"newton": 500, "lbfgs": 50000, "cg": 50000})


def _solve(plan, method, gtol, C_p=None):
    over = [*plan["overrides"], f"solver.method={method}", f"solver.gtol={gtol}",
            f"solver.maxiter={plan['maxiter'][method]}"]
    if C_p is not None:  # the reference's calibrated rim: every run solves one problem
        over.append(f"rim.strength={C_p!r}")
    scene = load_scene(preset=plan["preset"], overrides=over)
    t0 = time.perf_counter()
    try:
        result, _ = run_scene(scene)
    except Exception as exc:  # noqa: BLE001 - recorded, not dropped
        return dict(method=method, gtol=gtol, failed=repr(exc))
    c = result["curvature"]
    return dict(method=method, gtol=gtol, wall_seconds=time.perf_counter() - t0,
                converged=result["converged"], iterations=result["iterations"],
                function_evaluations=result["function_evaluations"],
                hessian_evaluations=result["hessian_evaluations"],
                force_norm_inf=result["force_norm_inf"], energy=result["energy"]["total"],
                sector_int_K=c["sector_band"]["int_K"], rim_int_K=c["rim_region"]["int_K"],
                message=result["message"], C_p=result["parameters"]["C_p"])


def work_precision(out: Path, quick: bool = False, methods=("newton", "lbfgs", "cg")) -> dict:
    """Run the work-precision study; write ``bench.json`` and ``work_precision.png``."""
    plan = QUICK if quick else FULL
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ref = _solve(plan, "newton", 1e-10)
    cp = ref.get("C_p")
    runs = [_solve(plan, m, g, cp) for m in methods for g in plan["tolerances"]]
    for r in runs:
        if "failed" in r or "failed" in ref:
            continue
        r["energy_error"] = abs(r["energy"] - ref["energy"]) / abs(ref["energy"])
        r["sector_error"] = abs(r["sector_int_K"] - ref["sector_int_K"]) / max(
            abs(ref["sector_int_K"]), 1e-300)
        r["rim_error"] = abs(r["rim_int_K"] - ref["rim_int_K"]) / max(abs(ref["rim_int_K"]),
                                                                     1e-300)
    summary = json_ready(dict(plan=plan, reference=ref, runs=runs, provenance=provenance()))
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
            ax.loglog(t, err, "o-", label=method)
            for r, e in zip(rs, err, strict=True):
                if not r["converged"]:
                    ax.plot(r["wall_seconds"], e, "kx", ms=10)
    for ax, title in zip(axes, ("energy", "rim-region ∫K"), strict=True):
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel(f"relative error of the {title}")
        ax.legend(title="x: not converged")
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
