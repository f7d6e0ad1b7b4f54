"""The paper scene's process wall, this tree against a baseline tree, interleaved.

    python benchmarks/bench_paper_wall.py --baseline /work/ab-base
        [--model lattice|fem] [--out benchmarks/data] [--repeats 3] [--threads auto]

Runs ``dcone run --preset paper --model MODEL --no-progress`` as a fresh process per run,
alternating the baseline tree (a ``git worktree`` of the commit to compare
against) and this tree: B, A, B, A, ... ``--repeats`` times each. Both use this
interpreter; each run imports the package from its own tree (``PYTHONPATH``,
checked against ``compare.__file__``), from a neutral working directory. The
host's speed drifts by up to 2x between hours, so only the ratio of runs made
side by side is read: ``ratio`` is the baseline's mean wall over this tree's
(``ratio_median`` and ``ratio_min`` of the medians and the fastest runs, which
one run slowed by a neighbour moves less).
Each run records the load average at its start, its wall, the solve's
``solver_seconds`` and ``wall_seconds`` from ``result.json``, the energy, the
outer passes and the lifted regions (the plate: also its Newton iterations and
the adaptive ladder's dofs and summary). Writes ``paper_wall.json`` for the
lattice and ``paper_wall_fem.json`` for the plate (with the machine, the
versions and both trees' commits). Run it on a quiet machine:
any other load is a neighbour.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]
# the CLI's entry point, run in a fresh interpreter from the tree on PYTHONPATH
LAUNCH = ("import sys, compare; from compare.cli import main; "
          "assert compare.__file__.startswith({root!r}), compare.__file__; "
          "sys.argv = ['dcone', 'run', '--preset', 'paper', '--model', {model!r}, "
          "'--out', {out!r}, '--no-progress', '--set', 'solver.threads={threads}']; main()")


def _load() -> float:
    """The 1-minute load average."""
    return float(Path("/proc/loadavg").read_text().split()[0])


def _commit(root: Path) -> str:
    r = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                       text=True)
    return r.stdout.strip()


def run_once(root: Path, out: Path, threads: str, model: str = "lattice") -> dict:
    """One ``dcone run --preset paper`` of the tree ``root`` into ``out``.

    Returns
    -------
    dict
        ``wall_seconds`` (the process), ``load`` (before it), ``solver_seconds``,
        ``result_wall_seconds``, ``energy``, ``converged``, ``outer_iterations``,
        ``lifted_regions``, ``threads``.
    """
    shutil.rmtree(out, ignore_errors=True)
    env = dict(os.environ, PYTHONPATH=str(root))
    code = LAUNCH.format(root=str(root), out=str(out), threads=threads, model=model)
    load = _load()
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", code], cwd=tempfile.gettempdir(), env=env,
                          capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        raise RuntimeError(f"dcone run from {root} failed:\n{proc.stderr}")
    res = json.loads((out / "result.json").read_text())
    out = dict(wall_seconds=wall, load=load, solver_seconds=res.get("solver_seconds"),
               result_wall_seconds=res["wall_seconds"], energy=res["energy"]["total"],
               converged=res["converged"], outer_iterations=res["outer_iterations"],
               lifted_regions=res["lifted_regions"], threads=res["threads"])
    if model == "fem":
        ladder = res.get("adaptivity") or {}
        out.update(iterations=res["iterations"], push_force=res["push_force"],
                   dofs=[lv["dofs"] for lv in ladder.get("levels", [])],
                   level_seconds=[lv["seconds"] for lv in ladder.get("levels", [])],
                   summary=ladder.get("summary"))
    return out


def _summary(runs: list, tree: str) -> dict:
    walls = [r["wall_seconds"] for r in runs if r["tree"] == tree]
    solves = [r["solver_seconds"] for r in runs if r["tree"] == tree and
              r["solver_seconds"] is not None]
    return dict(wall_mean=statistics.fmean(walls), wall_median=statistics.median(walls),
                wall_min=min(walls), solver_mean=statistics.fmean(solves) if solves else None)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", type=Path, required=True,
                    help="root of the baseline tree (a git worktree)")
    ap.add_argument("--out", type=Path, default=HERE / "benchmarks" / "data")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", default="auto", help="solver.threads of every run")
    ap.add_argument("--model", choices=("lattice", "fem"), default="lattice")
    args = ap.parse_args()
    trees = dict(baseline=args.baseline.resolve(), current=HERE)
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(args.repeats):
            for tree in ("baseline", "current"):
                r = run_once(trees[tree], Path(tmp) / "run", args.threads, args.model)
                runs.append(dict(r, tree=tree, repeat=rep))
                print(json.dumps(runs[-1]), flush=True)
    summary = {t: _summary(runs, t) for t in trees}
    base, cur = summary["baseline"], summary["current"]
    summary["ratio"] = base["wall_mean"] / cur["wall_mean"]
    # robust to one run slowed by a neighbour: the medians, and the fastest of each
    summary["ratio_median"] = base["wall_median"] / cur["wall_median"]
    summary["ratio_min"] = base["wall_min"] / cur["wall_min"]
    versions = {p: metadata.version(p) for p in ("numpy", "scipy", "numba", "pypardiso", "mkl")}
    doc = dict(benchmark="paper_wall", model=args.model,
               command=f"dcone run --preset paper --model {args.model} --no-progress",
               threads_setting=args.threads, runs=runs, summary=summary,
               commits={t: _commit(root) for t, root in trees.items()},
               machine=dict(machine=platform.machine(), cpu_count=os.cpu_count(),
                            processor=platform.processor(), python=platform.python_version()),
               versions=versions, time=time.strftime("%Y-%m-%dT%H:%M:%S%z"))
    args.out.mkdir(parents=True, exist_ok=True)
    name = "paper_wall.json" if args.model == "lattice" else "paper_wall_fem.json"
    (args.out / name).write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
