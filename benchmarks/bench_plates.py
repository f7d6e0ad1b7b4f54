"""FEM work-precision on the verification plates
(:func:`compare.studies.bench.plate_work_precision`), or with ``--peer`` the
supported-edge Argyris plates against NGSolve
(:func:`compare.studies.bench.plate_peer_record`, the same study and record as
``dcone bench``'s; the ``ngsolve`` extra, dcone alone without it).

    python benchmarks/bench_plates.py --out benchmarks/results [--sizes 0.2 0.1414 ...]
    python benchmarks/bench_plates.py --peer --out benchmarks/data

Writes ``OUT/plates.json`` and ``OUT/plates.png``, or ``OUT/plates_peer.json``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")


def main(argv=None):
    from compare.scene.output import provenance
    from compare.studies.bench import (
        PEER_ELEMENTS,
        PEER_SIZES,
        PLATE_ELEMENTS,
        PLATE_SIZES,
        peer_summary_lines,
        plate_peer_record,
        plate_summary_lines,
        plate_work_precision,
        plot_plates,
    )

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--peer", action="store_true",
                    help="the clamped FvK disks against NGSolve (default sizes and elements: "
                         "compare.studies.bench.PEER_SIZES, PEER_ELEMENTS)")
    ap.add_argument("--sizes", type=float, nargs="+")
    ap.add_argument("--elements", nargs="+")
    args = ap.parse_args(argv)
    from dcone.runtime import keep_freed_memory

    keep_freed_memory()  # as the dcone command: no page faults on large temporaries
    args.out.mkdir(parents=True, exist_ok=True)
    if args.peer:
        study = plate_peer_record(args.sizes or PEER_SIZES, args.elements or PEER_ELEMENTS)
        (args.out / "plates_peer.json").write_text(json.dumps(study, indent=2) + "\n")
        if study["skipped"]:
            print(study["skipped"])
        print("\n".join(peer_summary_lines(study)))
        return
    args.sizes, args.elements = args.sizes or PLATE_SIZES, args.elements or PLATE_ELEMENTS
    results = plate_work_precision(args.sizes, args.elements)
    (args.out / "plates.json").write_text(json.dumps(
        dict(sizes=args.sizes, results=results, provenance=provenance()), indent=2) + "\n")
    plot_plates(results, args.out / "plates.png")
    print("\n".join(plate_summary_lines(results)))


if __name__ == "__main__":
    main()
