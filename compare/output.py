"""Run directories: provenance, atomic writing, the surface file."""

from __future__ import annotations

import json
import os
import platform
import shutil
import subprocess
import tempfile
import time
from importlib import metadata
from pathlib import Path

import numpy as np

PACKAGES = ("numpy", "scipy", "meshio", "gmsh", "scikit-fem", "pydantic", "pypardiso", "cholespy")


def provenance() -> dict:
    """Version, git commit, package versions, machine and time of a run."""
    import dcone

    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    commit = None
    try:
        here = Path(__file__).resolve().parent
        commit = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"],
            capture_output=True, text=True, timeout=5, check=True,
        ).stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        pass
    from dcone.runtime import freed_memory_kept

    return dict(
        version=dcone.__version__,
        git_commit=commit,
        malloc_keeps_freed_memory=freed_memory_kept(),
        packages=versions,
        python=platform.python_version(),
        machine=platform.machine(),
        cpu_count=os.cpu_count(),
        time=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    )


def write_surface(path: Path, points, triangles, point_data: dict) -> None:
    """``surface.vtu``: deformed points (N, 3), triangle cells, point data."""
    import meshio

    mesh = meshio.Mesh(
        np.asarray(points, dtype=float),
        [("triangle", np.asarray(triangles, dtype=np.int64))],
        point_data={k: np.asarray(v, dtype=float) for k, v in point_data.items()},
    )
    meshio.write(str(path), mesh, file_format="vtu")


SURFACE = "surface.vtu"
PARTIAL_SURFACE = "surface.partial.vtu"
NOT_CONVERGED = "NOT_CONVERGED"


def run_files(config_text: str, result: dict, surface: dict) -> dict:
    """The files of a run directory, for :func:`write_run`.

    A converged run gets ``surface.vtu``. A run that did not converge keeps its
    ``result.json`` (``converged: false``) but its surface goes to
    ``surface.partial.vtu`` beside a ``NOT_CONVERGED`` marker holding the
    solver's message, so that nothing reading ``surface.vtu`` mistakes it for
    a finished result.

    Parameters
    ----------
    config_text : str
        The resolved scene as TOML.
    result : dict
        The JSON-ready result contract.
    surface : dict
        ``points``, ``triangles``, ``reference`` and optional ``point_data``.
    """

    def writer(path, s=surface):
        write_surface(path, s["points"], s["triangles"],
                      {"reference": s["reference"], **s.get("point_data", {})})

    files = {"config.toml": config_text, "result.json": result}
    if result.get("converged"):
        files[SURFACE] = writer
    else:
        files[PARTIAL_SURFACE] = writer
        files[NOT_CONVERGED] = f"{result.get('message') or 'not converged'}\n"
    return files


def is_finished(directory) -> bool:
    """True when ``directory`` holds a finished (converged) run.

    That is: ``result.json`` says ``converged: true``, ``surface.vtu`` and
    ``config.toml`` are present, and there is no ``NOT_CONVERGED`` marker. An
    unreadable ``result.json`` counts as unfinished.
    """
    d = Path(directory)
    if (d / NOT_CONVERGED).exists() or not (d / SURFACE).exists() \
            or not (d / "config.toml").exists():
        return False
    try:
        return json.loads((d / "result.json").read_text()).get("converged") is True
    except (OSError, ValueError):
        return False


class RunDirectoryExists(FileExistsError):
    pass


def write_run(out: Path, files: dict, overwrite: bool = False) -> Path:
    """Write a run directory atomically.

    ``files`` maps names to ``str`` (text), ``dict`` (JSON) or a callable
    ``f(path)`` that writes the file. Everything goes to a temporary sibling
    directory which is renamed to ``out`` only when complete, so ``out`` is
    either absent, the previous run, or the whole new run.

    Raises
    ------
    RunDirectoryExists
        If ``out`` exists and ``overwrite`` is false.
    """
    out = Path(out)
    if out.exists() and not overwrite:
        raise RunDirectoryExists(f"output directory {str(out)!r} exists (use --overwrite)")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    try:
        for name, content in files.items():
            target = tmp / name
            if callable(content):
                content(target)
            elif isinstance(content, dict):
                target.write_text(json.dumps(content, indent=2, allow_nan=False) + "\n")
            else:
                target.write_text(content)
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            out.rename(old)
            tmp.rename(out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary sibling ``.<name>.tmp`` and a rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def atomic_write_csv(path: Path, rows: list[dict]) -> None:
    """A table of dict rows (columns: every key, first-seen order) written atomically."""
    import csv
    import io

    cols = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())
