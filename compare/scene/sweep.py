"""``dcone sweep``: a cartesian product of scene overrides, one run directory per
point, on any ``concurrent.futures.Executor`` (a local process pool, or dask).

Sweep file (contract)::

    base = "paper"                 # a preset name or a scene file path
    [set]                          # fixed overrides
    "sheet.size" = 16
    [grid]                         # lists; their cartesian product is swept
    "sheet.thickness" = [0.2, 0.1]
    model = ["lattice", "fem"]

Each point runs in ``OUT/<hash>/`` where the hash is of its resolved config,
written atomically; a re-run skips finished (converged) points and retries
failed and non-converged ones. A failed point is recorded in
``OUT/<hash>.failed.json``, a non-converged one keeps its run directory with
the ``NOT_CONVERGED`` marker; neither stops the sweep. The gathered table is
``OUT/sweep.csv`` and ``OUT/sweep.nc`` (xarray, dims = the swept keys), both
with each point's ``hash`` (its directory) and ``status`` (:func:`point_status`).

A sweep file must have a non-empty ``[grid]``; a grid of more than
``max_points`` points (the product of its list lengths) is refused before any
point is built. The executor spec is ``local[:N]``, ``dask-local[:N]`` or
``dask:[tcp://|tls://]HOST:PORT`` (:func:`parse_executor`). Pool workers die with
the process that started them, also when it is killed with SIGKILL.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import itertools
import json
import logging
import math
import os
import re
import signal
import socket
import sys
import threading
import time
import traceback
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from pathlib import Path

from compare.scene.config import PRESETS, ConfigError, load_scene, read_toml, to_toml
from compare.scene.output import NOT_CONVERGED, is_finished
from compare.scene.report import get_path

COLUMNS = [
    ("converged",), ("iterations",), ("wall_seconds",), ("force_norm_inf",), ("epsilon",),
    ("push_force",), ("profile_slope_OP",), ("aperture_deg",), ("lifted_regions",),
    ("energy", "stretch"), ("energy", "bend"), ("energy", "total"),
    ("curvature", "K_rim_over_K0"), ("curvature", "Crr_over_Ctt_rim"),
    ("curvature", "negative_band_width"),
    ("curvature", "sector_band", "int_K"), ("curvature", "sector_band", "int_abs_K"),
    ("curvature", "core", "int_K"), ("curvature", "rim_region", "int_K"),
]


MAX_POINTS = 10_000  # the largest grid run without --max-points
CONNECT_TIMEOUT = 10.0  # seconds to reach a dask scheduler
EXECUTOR_GRAMMAR = "local:N, dask-local:N or dask:HOST:PORT"
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
WATCH_INTERVAL = 0.5  # seconds between a worker's checks of its parent


def _literal(v) -> str:
    return to_toml({"v": v}).split("=", 1)[1].strip()


def load_sweep(path: str | Path, max_points: int = MAX_POINTS) -> dict:
    """Read and check a sweep file; every point's scene is validated up front.

    Parameters
    ----------
    path : str or Path
        The sweep file.
    max_points : int
        The largest grid accepted; its size is the product of the list lengths,
        checked before any point is built.

    Returns
    -------
    dict
        ``base``, ``set``, ``grid`` and ``points``: a list of (overrides dict, Scene).

    Raises
    ------
    ConfigError
        Naming the key (and, for a bad point, its overrides); for an empty file,
        a missing or empty ``[grid]`` and a grid of more than ``max_points`` points.
    """
    p = Path(path)
    doc = read_toml(p, "sweep file")
    if not doc:
        # silently running the default scene would hide a wrong or truncated file
        raise ConfigError(f"sweep file {str(p)!r} is empty: it needs a [grid] table of "
                          "the keys to sweep")
    unknown = set(doc) - {"base", "set", "grid"}
    if unknown:
        raise ConfigError(f"unknown sweep key(s) {sorted(unknown)}; expected base, set, grid")
    base = doc.get("base", "paper")
    fixed = doc.get("set", {})
    grid = doc.get("grid", {})
    if not isinstance(base, str):
        raise ConfigError(f"base = {base!r} must be a preset name or a scene file path")
    if not isinstance(fixed, dict) or not isinstance(grid, dict):
        raise ConfigError("[set] and [grid] must be tables")
    if "grid" not in doc:
        raise ConfigError(f"sweep file {str(p)!r} has no [grid] table: nothing to sweep "
                          "(dcone run solves one scene)")
    if not grid:
        raise ConfigError(f"sweep file {str(p)!r}: [grid] is empty; give each swept key "
                          "a list of values")
    for key, vals in grid.items():
        if not isinstance(vals, list) or not vals:
            raise ConfigError(f"grid.{key} = {vals!r} must be a non-empty list")
    # the size from the list lengths alone: a huge grid is never expanded
    size = math.prod(len(vals) for vals in grid.values())
    if size > max_points:
        dims = " x ".join(f"{key} {len(vals)}" for key, vals in grid.items())
        raise ConfigError(f"[grid] has {size} points ({dims}), more than "
                          f"--max-points {max_points}")
    preset, config = (base, None) if base in PRESETS else (None, (p.parent / base))
    if config is not None and not config.exists():
        raise ConfigError(f"base = {base!r} is neither a preset ({', '.join(sorted(PRESETS))}) "
                          f"nor a scene file ({str(config)!r} not found)")
    keys = list(grid)
    points = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        over = {**fixed, **dict(zip(keys, combo, strict=True))}
        model = over.pop("model", None)
        items = [f"{k}={_literal(v)}" for k, v in over.items()]
        try:
            scene = load_scene(config, preset, items, model)
        except ConfigError as exc:
            raise ConfigError(f"point {dict(zip(keys, combo, strict=True))}: {exc}") from None
        points.append((dict(zip(keys, combo, strict=True)), scene))
    return dict(base=base, set=fixed, grid=grid, keys=keys, points=points)


def point_hash(scene) -> str:
    return hashlib.sha1(to_toml(scene.model_dump()).encode()).hexdigest()[:16]


def run_point(scene_doc: dict, directory: str) -> dict:
    """Solve one point into ``directory`` (module level: picklable for any executor).

    Returns a status dict, ``status`` one of ``done``, ``not_converged`` (the run
    directory is written with its ``NOT_CONVERGED`` marker) or ``failed`` (an
    exception, recorded in ``<hash>.failed.json``); never raises for a solver or
    input failure.
    """
    import os

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")
    from dcone.runtime import keep_freed_memory, release_freed_memory

    keep_freed_memory()  # a worker process's own malloc (once per process)
    from compare.scene.config import validate_scene
    from compare.scene.run import run_or_reuse

    d = Path(directory)
    failed = d.with_name(d.name + ".failed.json")
    try:
        scene = validate_scene(scene_doc)
        result, _ = run_or_reuse(scene, d, worker=True)
        if failed.exists():
            failed.unlink()
        ok = bool(result["converged"])
        return dict(dir=str(d), status="done" if ok else "not_converged", converged=ok,
                    message=result.get("message"))
    except Exception as exc:  # noqa: BLE001 - a failed point is recorded, never fatal
        failed.write_text(json.dumps(dict(error=repr(exc), traceback=traceback.format_exc()),
                                     indent=2) + "\n")
        return dict(dir=str(d), status="failed", error=repr(exc))
    finally:
        # give the point's memory back: a long-lived (dask) worker would
        # otherwise keep the largest point's peak resident for the whole sweep
        release_freed_memory()


def _ignore_sigint():
    # pool workers share the terminal's process group: Ctrl-C is the parent's
    # to handle (it stops them), not a KeyboardInterrupt traceback in each worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _die_with_parent() -> bool:
    """Ask Linux to SIGKILL this process when its parent exits (``PR_SET_PDEATHSIG``).

    Returns
    -------
    bool
        Whether the kernel took the request (False off Linux).
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent: int, interval: float = WATCH_INTERVAL,
                  main: int | None = None) -> threading.Thread:
    """End this process once it is orphaned: a daemon thread polls ``os.getppid()``.

    The fallback where the parent-death signal is not available. An orphan is
    re-parented (to init or a subreaper), so its parent pid changes.

    Parameters
    ----------
    parent : int
        The parent's pid as this process saw it at its start.
    interval : float
        Seconds between checks.
    main : int, optional
        The pid of the process that started the pool: its absence also counts,
        for a parent that died before this process read ``parent``.
    """

    def orphaned() -> bool:
        if os.getppid() != parent:
            return True
        if main is None:
            return False
        try:
            os.kill(main, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            return False
        return False

    def watch():
        while not orphaned():
            time.sleep(interval)
        os._exit(1)  # the re-run removes what the point left half-written

    t = threading.Thread(target=watch, name="dcone-parent-watch", daemon=True)
    t.start()
    return t


def _init_worker(main: int) -> None:
    """Initializer of a local pool worker: the parent owns Ctrl-C and SIGTERM,
    and the worker never outlives it (an orphan would go on solving the
    remaining points into the out dir and then hold its memory, idle)."""
    _ignore_sigint()
    # a forked worker inherits the parent's SIGTERM handler; terminate() must kill
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    parent = os.getppid()
    _die_with_parent()
    _watch_parent(parent, main=main)


class _DropCancelled(logging.Filter):
    """Drop dask's warning about a task cancelled by its worker's close."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "ended with CancelledError" not in record.getMessage()


class _DropCancelledCascade(logging.Filter):
    """Drop the event loop's report of a result cascaded onto a future the sweep
    had cancelled: dask's executor sets each finished task's result on its
    concurrent future from a callback, and a task that finishes while the
    futures are being cancelled (Ctrl-C, SIGTERM) meets one already cancelled
    (``InvalidStateError: CANCELLED``). Expected then, so not printed."""

    def filter(self, record: logging.LogRecord) -> bool:
        from concurrent.futures import InvalidStateError

        exc = record.exc_info[1] if record.exc_info else None
        return not (isinstance(exc, InvalidStateError) and "CANCELLED" in str(exc))


def _quiet_cancel() -> None:
    """Before the sweep cancels its dask futures: not a traceback for the race
    :class:`_DropCancelledCascade` describes."""
    log = logging.getLogger("tornado.application")
    if not any(isinstance(f, _DropCancelledCascade) for f in log.filters):
        log.addFilter(_DropCancelledCascade())


def _setup_dask_workers(client) -> None:
    """Make the LocalCluster's workers (also restarted ones) ignore SIGINT and
    die with the process that started them.

    They share the terminal's process group; without this a Ctrl-C prints a
    KeyboardInterrupt traceback from every worker while the sweep stops them.
    dask's own parent-alive pipe ends an orphaned worker too, but only once its
    monitor thread gets the interpreter; the parent-death signal does not wait.
    A worker closed with a point in progress (Ctrl-C, SIGTERM) warns that the
    point's task "ended with CancelledError": expected then, so not printed.
    """
    from distributed.diagnostics.plugin import WorkerPlugin

    class WorkerSetup(WorkerPlugin):
        name = "dcone-worker-setup"

        def setup(self, worker):
            if threading.current_thread() is threading.main_thread():
                _ignore_sigint()
            _die_with_parent()
            log = logging.getLogger("distributed.worker.state_machine")
            if not any(isinstance(f, _DropCancelled) for f in log.filters):
                log.addFilter(_DropCancelled())

    client.register_plugin(WorkerSetup())


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread: a sweep stops on it as on Ctrl-C."""


@contextlib.contextmanager
def sigterm_stops():
    """Within the block, SIGTERM raises :class:`Terminated` (a KeyboardInterrupt).

    Without it SIGTERM ends the process at once: the workers are left running
    and the temporaries of the points in progress are left in the out dir.
    Outside the main thread (where no handler can be set) this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise Terminated

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def parse_executor(spec: str) -> tuple[str, int | str]:
    """Check an executor spec.

    Parameters
    ----------
    spec : str
        ``local[:N]`` (a process pool), ``dask-local[:N]`` (a LocalCluster), N a
        whole number of at least 1 (default 1), or ``dask:HOST:PORT``,
        ``dask:tcp://HOST:PORT``, ``dask:tls://HOST:PORT`` (a running scheduler).

    Returns
    -------
    kind : str
        ``local``, ``dask-local`` or ``dask``.
    n_or_address : int or str
        The number of workers, or the scheduler's address with its protocol.

    Raises
    ------
    ConfigError
        Naming the spec and the part of it that is wrong.
    """
    kind, sep, arg = spec.partition(":")
    if kind in ("local", "dask-local"):
        if not sep:
            return kind, 1
        if not re.fullmatch(r"[0-9]+", arg) or int(arg) < 1:
            raise ConfigError(f"--executor {spec!r}: N = {arg!r} must be a whole number "
                              "of at least 1")
        return kind, int(arg)
    if kind == "dask":
        if not arg:
            raise ConfigError(f"--executor {spec!r}: dask needs the scheduler address, "
                              "dask:HOST:PORT")
        protocol, has_protocol, rest = arg.partition("://")
        if not has_protocol:
            protocol, rest = "tcp", arg
        host, colon, port = rest.rpartition(":")
        if protocol not in ("tcp", "tls") or not colon or not host or "/" in rest:
            raise ConfigError(f"--executor {spec!r}: expected dask:HOST:PORT or "
                              f"dask:tcp://HOST:PORT, got address {arg!r}")
        if not re.fullmatch(r"[0-9]+", port) or not 1 <= int(port) <= 65535:
            raise ConfigError(f"--executor {spec!r}: port {port!r} must be a whole number "
                              "from 1 to 65535")
        return kind, f"{protocol}://{rest}"
    raise ConfigError(f"--executor {spec!r}: expected {EXECUTOR_GRAMMAR}")


def _reason(exc: BaseException) -> str:
    if isinstance(exc, TimeoutError) and not getattr(exc, "strerror", None):
        return f"no answer within {CONNECT_TIMEOUT:g} s"
    return getattr(exc, "strerror", None) or str(exc) or type(exc).__name__


def _connect(spec: str, address: str):
    """A dask Client on the scheduler at ``address``, or a ConfigError within
    :data:`CONNECT_TIMEOUT` saying why not."""
    from distributed import Client

    written = spec.partition(":")[2]
    host, _, port = address.partition("://")[2].rpartition(":")
    try:
        # a plain TCP probe first: a wrong host or a closed port is known at once,
        # where the client would retry it until its timeout
        with socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT):
            pass
        return Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"--executor {spec!r}: cannot connect to the scheduler at "
                          f"{written} ({_reason(exc)})") from None


def make_executor(spec: str):
    """``local:N`` (process pool), ``dask-local:N`` (a LocalCluster) or
    ``dask:HOST:PORT`` (a running scheduler); the spec as :func:`parse_executor`.

    Returns
    -------
    executor : concurrent.futures.Executor
    close : callable
        ``close(cancel=False)``: wait for the submitted points and release the
        workers; with ``cancel=True`` (Ctrl-C) drop the queued points and stop
        the running ones at once (their temporaries are removed by
        :func:`remove_temporaries`).

    Raises
    ------
    ConfigError
        For a bad spec, a missing dask.distributed or an unreachable scheduler.
    """
    kind, arg = parse_executor(spec)
    if kind == "local":
        ex = ProcessPoolExecutor(max_workers=arg, initializer=_init_worker,
                                 initargs=(os.getpid(),))

        def close_pool(cancel=False):
            if cancel and hasattr(ex, "terminate_workers"):  # Python >= 3.14
                ex.terminate_workers()
            elif cancel:
                # shutdown() forgets the workers, so take them first; the queued
                # points would otherwise still run to the end before the exit
                procs = list((getattr(ex, "_processes", None) or {}).values())
                ex.shutdown(wait=False, cancel_futures=True)
                for p in procs:
                    p.terminate()
                for p in procs:
                    p.join()
            ex.shutdown(wait=True)

        return ex, close_pool
    if kind in ("dask-local", "dask"):
        try:
            from distributed import Client, LocalCluster
        except ImportError as exc:
            raise ConfigError(f"--executor {spec!r} needs dask.distributed: "
                              "pip install 'dcone[dask]'") from exc
        if kind == "dask-local":
            cluster = LocalCluster(n_workers=arg, threads_per_worker=1,
                                   processes=True, dashboard_address=None)
            client = Client(cluster)
            _setup_dask_workers(client)

            def close_cluster(cancel=False):
                if cancel:
                    # the scheduler's and nannies' warnings about the cancelled and
                    # killed workers are expected after Ctrl-C, not news
                    logging.getLogger("distributed").setLevel(logging.ERROR)
                    _quiet_cancel()
                    ex.shutdown(wait=False)  # cancels the submitted futures
                client.close()
                cluster.close()

            close = close_cluster
        else:
            client = _connect(spec, arg)

            def close_client(cancel=False):
                if cancel:
                    _quiet_cancel()
                    ex.shutdown(wait=False)
                client.close()

            close = close_client
        ex = client.get_executor()
        return ex, close
    raise AssertionError(kind)  # parse_executor knows no other kind


# a point's temporaries as compare.scene.output.write_run names them: its
# 16-hex hash, then tmp-<pid>-<random> or old-<pid>
_POINT_TEMPORARY = re.compile(r"^\.[0-9a-f]{16}\.(?:tmp-(\d+)-.+|old-(\d+))$")


def remove_temporaries(out: Path) -> list[Path]:
    """Remove what a point or the table left half-written in ``out``.

    Only the sweep's own names: the temporary run directories of
    :func:`compare.scene.output.write_run` (``.<hash>.tmp-<pid>-*``, and
    ``.<hash>.old-<pid>`` of a replaced run) whose writer no longer runs, and
    the table's temporaries; never a result, and nothing else a user keeps
    beside the points (a ``--out`` may be any directory).
    """
    from compare.scene.output import _pid_alive, _remove

    out = Path(out)
    gone = []
    if not out.is_dir():
        return gone
    for stale in out.iterdir():
        m = _POINT_TEMPORARY.match(stale.name)
        if m:
            pid = int(m.group(1) or m.group(2))
            if _pid_alive(pid):
                continue
        elif stale.name not in (".sweep.csv.tmp", ".sweep.nc.tmp"):
            continue
        _remove(stale)
        gone.append(stale)
    return gone


def run_sweep(sweep: dict, out: Path, executor: Executor, progress=None) -> dict:
    """Submit every unfinished point, gather all points into the table.

    Finished (converged) points are skipped; failed, non-converged and missing
    ones are submitted. On ``KeyboardInterrupt`` the submitted futures are
    cancelled and the interrupt re-raised (the caller stops the executor).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # temporaries of points whose worker died mid-write: never results
    remove_temporaries(out)
    jobs = {}
    skipped = 0
    try:
        for params, scene in sweep["points"]:
            d = out / point_hash(scene)
            if is_finished(d):
                skipped += 1
                if progress is not None:  # a resumed sweep's bar counts its reused points
                    progress(dict(dir=str(d), status="reused"))
                continue
            jobs[executor.submit(run_point, scene.model_dump(), str(d))] = (params, d)
        statuses = []
        for fut in as_completed(jobs):
            try:
                statuses.append(fut.result())
            except Exception as exc:  # noqa: BLE001 - a killed worker loses only its point
                params, d = jobs[fut]
                error = f"worker lost: {exc!r}"
                # the worker could not record it: the table must say failed, not missing
                d.with_name(d.name + ".failed.json").write_text(
                    json.dumps(dict(error=error, params=params), indent=2) + "\n")
                statuses.append(dict(dir=str(d), status="failed", error=error, params=params))
            if progress is not None:
                progress(statuses[-1])
    except KeyboardInterrupt:
        for fut in jobs:
            fut.cancel()
        raise
    # every submitted point has ended: what a killed one left half-written goes
    remove_temporaries(out)
    table = gather(sweep, out)
    return dict(submitted=len(jobs), skipped=skipped, statuses=statuses, table=table)


def point_status(out: Path, h: str) -> str:
    """``done`` (finished), ``failed`` (``<hash>.failed.json``), ``not_converged``
    (a run directory without a finished result) or ``missing``."""
    d = Path(out) / h
    if is_finished(d):
        return "done"
    if d.with_name(f"{h}.failed.json").exists():
        return "failed"
    if (d / NOT_CONVERGED).exists() or (d / "result.json").exists():
        return "not_converged"
    return "missing"


def gather(sweep: dict, out: Path) -> list[dict]:
    """One row per point (swept keys, hash, status, result columns) -> sweep.csv, sweep.nc."""
    from compare.scene.output import atomic_write_csv

    rows = []
    for params, scene in sweep["points"]:
        h = point_hash(scene)
        res_path = out / h / "result.json"
        row = {k: v for k, v in params.items()}
        row["hash"] = h
        row["status"] = point_status(out, h)
        if res_path.exists():
            res = json.loads(res_path.read_text())
            for path in COLUMNS:
                row[".".join(path)] = get_path(res, path)
        rows.append(row)
    atomic_write_csv(out / "sweep.csv", rows)
    try:
        _write_netcdf(rows, sweep["keys"], out)
    except ImportError:
        pass
    return rows


def _write_netcdf(rows, keys, out: Path):
    import numpy as np
    import pandas as pd
    import xarray as xr

    df = pd.DataFrame(rows)
    text = ["hash", "status"]  # strings: which point, and whether it finished
    num = [c for c in df.columns if c not in keys and c not in text]
    for c in num:
        df[c] = pd.to_numeric(df[c], errors="coerce").astype(float)
    for c in text:
        df[c] = df[c].astype(str)
    cols = text + num
    ds = xr.Dataset.from_dataframe(df.set_index(keys)[cols]) if keys else xr.Dataset(
        {c: ((), df[c].iloc[0]) for c in cols})
    tmp = out / ".sweep.nc.tmp"
    ds.attrs["note"] = ("dcone sweep; status: done, failed, not_converged or missing; NaN "
                        "where a point failed or a measure does not apply")
    ds.to_netcdf(tmp, engine="scipy")
    tmp.replace(out / "sweep.nc")
    del np
