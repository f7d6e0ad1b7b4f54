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


def package_versions(names) -> dict:
    """name -> installed version of each package (None where it is not installed)."""
    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def provenance() -> dict:
    """Version, git commit, package versions, machine and time of a run."""
    import dcone

    versions = package_versions(PACKAGES)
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


class OutputError(ValueError):
    """An output path that a command must not or cannot write; nothing was touched."""


def is_run_directory(directory) -> bool:
    """True when ``directory`` is a run directory that dcone wrote.

    Its mark is a ``result.json`` whose object carries ``provenance`` (every run
    directory has one, converged or not). An empty directory counts too: replacing
    it loses nothing.
    """
    d = Path(directory)
    if not d.is_dir() or d.is_symlink():
        return False
    if not any(d.iterdir()):
        return True
    try:
        doc = json.loads((d / "result.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and "provenance" in doc


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_output(out: Path, replace: bool | None = None) -> None:
    """Refuse, before any solve, an output path that cannot or must not be written.

    Parameters
    ----------
    out : Path
        The ``--out`` of a command.
    replace : bool or None
        ``None``: ``out`` is a directory the command adds files to (created if
        absent). ``False``: a run directory that must not exist yet. ``True``
        (``--overwrite``): a run directory that may replace an existing one, but
        only one that dcone wrote (:func:`is_run_directory`), never the current
        directory or one that holds it.

    Raises
    ------
    OutputError
        Naming the path and the reason. Nothing is created or removed.
    """
    out = Path(out)
    shown = repr(str(out))
    if out.exists() or out.is_symlink():
        if not out.is_dir():
            raise OutputError(f"--out {shown} is a file, not a directory")
        if replace is False:
            raise OutputError(f"output directory {shown} exists (use --overwrite)")
        if replace:
            here = Path.cwd().resolve()
            if out.resolve() == here or out.resolve() in here.parents:
                raise OutputError(f"--out {shown} is the current directory or holds it: "
                                  "refusing to replace it")
            if not is_run_directory(out):
                raise OutputError(f"--out {shown} exists and is not a dcone run directory "
                                  "(no result.json with provenance): refusing to replace it")
    base = _nearest_existing(out.parent if replace is not None else out)
    if not base.is_dir():
        raise OutputError(f"--out {shown} cannot be written: {str(base)!r} is a file")
    try:
        # the only sure test of writability (root passes os.access on /proc)
        probe = Path(tempfile.mkdtemp(prefix=".dcone-probe-", dir=base))
        probe.rmdir()
    except OSError as exc:
        raise OutputError(f"--out {shown} cannot be written: {exc.strerror} "
                          f"({str(base)!r})") from None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # a killed process its parent has not reaped yet (a zombie: a sweep's
    # SIGKILLed worker before its nanny notices) still answers signal 0
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state != "Z"


def remove_stale_temporaries(out: Path) -> list[Path]:
    """Remove what an earlier :func:`write_run` of ``out`` left behind when killed.

    These are ``.<name>.tmp-<pid>-*`` and ``.<name>.old-<pid>`` beside ``out``
    whose process no longer runs; a live writer's are kept.
    """
    out = Path(out)
    gone = []
    if not out.parent.is_dir():
        return gone
    prefix = f".{out.name}."  # by prefix, not a glob: a name may hold [ * ?
    for stale in out.parent.iterdir():
        if not stale.name.startswith(prefix):
            continue
        rest = stale.name[len(prefix):]
        kind, _, tail = rest.partition("-")
        pid = tail.split("-", 1)[0]
        if kind not in ("tmp", "old") or not pid.isdigit() or _pid_alive(int(pid)):
            continue
        _remove(stale)
        gone.append(stale)
    return gone


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def write_run(out: Path, files: dict, overwrite: bool = False) -> Path:
    """Write a run directory atomically.

    ``files`` maps names to ``str`` (text), ``dict`` (JSON) or a callable
    ``f(path)`` that writes the file. Everything goes to a temporary sibling
    directory ``.<name>.tmp-<pid>-*`` which is renamed to ``out`` only when
    complete, so ``out`` is either absent, the previous run, or the whole new
    run. Temporaries that a killed earlier writer of ``out`` left are removed
    first (:func:`remove_stale_temporaries`).

    Raises
    ------
    RunDirectoryExists
        If ``out`` exists and ``overwrite`` is false.
    OutputError
        If ``out`` exists and is not a run directory (:func:`is_run_directory`):
        only what dcone wrote is ever replaced.
    """
    out = Path(out)
    if out.exists() and not overwrite:
        raise RunDirectoryExists(f"output directory {str(out)!r} exists (use --overwrite)")
    if (out.exists() or out.is_symlink()) and not is_run_directory(out):
        raise OutputError(f"--out {str(out)!r} exists and is not a dcone run directory "
                          "(no result.json with provenance): refusing to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)
    pid = os.getpid()
    old = out.with_name(f".{out.name}.old-{pid}")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-{pid}-", dir=out.parent))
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
            out.rename(old)
            tmp.rename(out)
            _remove(old)
        else:
            tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if old.exists() and not out.exists():  # interrupted between the two renames
            old.rename(out)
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
