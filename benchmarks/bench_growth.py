"""Lattice cost growth: the paper scene scaled at fixed R/R_p and h/R.

Each size runs in its own process (single-threaded BLAS/MKL), so that its peak
resident memory is its own; per size the wall time, Newton iterations, vertex
count, peak memory (and per vertex) and convergence are recorded, failed sizes
listed, the exponent of wall time against vertex count fitted (log-log least
squares) and the peak memory as a line, base + per vertex x vertices (the
form of the lattice's memory refusal, ``compare.scene.run``).

    python benchmarks/bench_growth.py --out benchmarks/results [--sides 30 60 120 240]
        [--h-over-r X] [--against TREE]

``--h-over-r`` sets h/R (default the paper's 0.102/38): the lattice is a thin
plate only for h below its spacing, so R_p = 600 at R = 380 needs h/R < 2.6e-3;
sizes where h would reach the spacing are refused before any solve.

``--against TREE`` also runs every size on the code in another checkout (e.g.
a ``git worktree`` of the commit before a change), interleaved with this one's,
and records the ratios of peak memory and of wall time (this / that): a
before/after comparison on one host at one time.

Writes ``OUT/growth.json`` and ``OUT/growth.png``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

R_OVER_RP = 38.0 / 60.0
H_OVER_R = 0.102 / 38.0
EPSILON = 0.095


def one(side: int, h_over_R: float = H_OVER_R) -> dict:
    """Solve one size in this process; returns the record (peak memory included)."""
    import resource
    import time

    import lattice
    from compare.measures.shape import lifted_regions
    from dcone.params import SceneParams
    from lattice.dcone import solve_dcone

    R = R_OVER_RP * side
    h = h_over_R * R
    lat = lattice.hexagon(side)
    t0 = time.perf_counter()
    res = solve_dcone(lat, SceneParams.from_tables(
        sheet=dict(size=side, thickness=h), rim=dict(radius=R), push=dict(deflection=EPSILON)))
    wall = time.perf_counter() - t0
    lr = lifted_regions(lat.points, res.positions, R)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB -> MiB (Linux)
    return dict(side=side, R=R, h=h, vertices=int(lat.n_vertices), wall_seconds=wall,
                iterations=int(res.iterations), outer_iterations=int(res.outer_iterations),
                converged=bool(res.success), message=res.message,
                force_norm_inf=float(res.force_norm_inf), lifted_regions=int(lr["count"]),
                peak_memory_mb=peak, kb_per_vertex=peak * 2**20 / 1e3 / lat.n_vertices,
                energy=res.energy["total"])


def run_size(side: int, timeout: float, tree: Path | None = None,
             h_over_R: float = H_OVER_R) -> dict:
    """One size in a child process: this checkout's code, or ``tree``'s (its own
    ``benchmarks/bench_growth.py --one``, its packages first on the path; an
    h/R other than the default is passed as ``--h-over-r``, which that tree's
    script must then know)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1", OMP_NUM_THREADS="1")
    script = __file__
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
        script = str(tree / "benchmarks" / "bench_growth.py")
    try:
        cmd = [sys.executable, script, "--one", str(side)]
        if h_over_R != H_OVER_R:
            cmd += ["--h-over-r", repr(h_over_R)]
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return dict(side=side, failed=f"timeout after {timeout:g} s")
    if p.returncode != 0:
        return dict(side=side, failed=p.stderr.strip().splitlines()[-1:])
    r = json.loads(p.stdout.strip().splitlines()[-1])
    r.setdefault("kb_per_vertex", r["peak_memory_mb"] * 2**20 / 1e3 / r["vertices"])
    return r


def describe(r: dict) -> str:
    """One size's line of the progress report."""
    if "failed" in r:
        return f"failed {r['failed']}"
    return (f"{r['wall_seconds']:.1f} s, {r['iterations']} it, {r['peak_memory_mb']:.0f} MB "
            f"({r['kb_per_vertex']:.1f} kB a vertex), converged {r['converged']}")


def fits(ok: list) -> tuple:
    """The wall-time exponent (log-log) and the memory line (least squares over
    the sizes from 60 up, where the fixed start-up no longer dominates)."""
    import numpy as np

    fit = memory = None
    if len(ok) >= 2:
        n = np.log([r["vertices"] for r in ok])
        slope, icpt = np.polyfit(n, np.log([r["wall_seconds"] for r in ok]), 1)
        fit = dict(exponent=float(slope), prefactor=float(np.exp(icpt)),
                   target_exponent=1.3, sizes=[r["side"] for r in ok])
    big = [r for r in ok if r["side"] >= 60]
    if len(big) >= 2:
        per, base = np.polyfit([r["vertices"] for r in big],
                               [r["peak_memory_mb"] * 2**20 for r in big], 1)
        memory = dict(base_gb=float(base / 1e9), kb_per_vertex=float(per / 1e3),
                      sizes=[r["side"] for r in big])
    return fit, memory


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    ap.add_argument("--sides", type=int, nargs="+", default=[30, 60, 120, 240])
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)  # child process
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds per size")
    ap.add_argument("--h-over-r", type=float, default=H_OVER_R, dest="h_over_R",
                    help="h/R of every size (default the paper's 0.102/38)")
    ap.add_argument("--against", type=Path, default=None,
                    help="another checkout to run every size on too, interleaved")
    args = ap.parse_args()
    from dcone.runtime import keep_freed_memory

    keep_freed_memory()  # as the dcone command: no page faults on large temporaries
    if args.one is not None:
        print(json.dumps(one(args.one, args.h_over_R)))
        return
    thick = [side for side in args.sides if args.h_over_R * R_OVER_RP * side >= 1.0]
    if not (args.h_over_R > 0) or thick:
        ap.error(f"--h-over-r = {args.h_over_R:g}: h = h/R x R must be positive and below "
                 f"the lattice spacing 1 at every size (reached at R_p = "
                 f"{', '.join(map(str, thick)) or '-'})")
    import numpy as np

    from compare.scene.output import provenance

    runs, against = [], []
    for side in args.sides:
        runs.append(run_size(side, args.timeout, h_over_R=args.h_over_R))
        print(f"R_p = {side}: {describe(runs[-1])}", flush=True)
        if args.against is not None:
            against.append(run_size(side, args.timeout, args.against, args.h_over_R))
            print(f"R_p = {side} ({args.against}): {describe(against[-1])}", flush=True)
    ok = [r for r in runs if "failed" not in r and r["converged"]]
    fit, memory = fits(ok)
    out = dict(R_over_Rp=R_OVER_RP, h_over_R=args.h_over_R, epsilon=EPSILON, runs=runs, fit=fit,
               memory_fit=memory, provenance=provenance())
    if args.against is not None:
        out["against"] = dict(tree=str(args.against), runs=against, ratios=[
            dict(side=a["side"], memory=a["peak_memory_mb"] / b["peak_memory_mb"],
                 wall=a["wall_seconds"] / b["wall_seconds"],
                 same_energy=a["energy"] == b["energy"])
            for a, b in zip(runs, against, strict=True) if "failed" not in a and "failed" not in b])
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "growth.json").write_text(json.dumps(out, indent=2) + "\n")
    if ok:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        N = np.array([r["vertices"] for r in ok])
        ax[0].loglog(N, [r["wall_seconds"] for r in ok], "o-", label="Newton")
        if fit:
            ax[0].loglog(N, fit["prefactor"] * N ** fit["exponent"], ":",
                         label=f"fit N^{fit['exponent']:.2f}")
            ax[0].loglog(N, ok[0]["wall_seconds"] * (N / N[0]) ** 1.3, "--", label="N^1.3")
        ax[0].set_xlabel("vertices")
        ax[0].set_ylabel("wall time (s)")
        ax[0].legend()
        ax[1].loglog(N, [r["peak_memory_mb"] for r in ok], "s-")
        ax[1].set_xlabel("vertices")
        ax[1].set_ylabel("peak memory (MB)")
        fig.tight_layout()
        fig.savefig(args.out / "growth.png", dpi=110)


if __name__ == "__main__":
    main()
