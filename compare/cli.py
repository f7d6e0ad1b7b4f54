"""The ``dcone`` command line: a thin layer over :mod:`compare.scene.run`."""

from __future__ import annotations

import os
import sys
from pathlib import Path

# numpy's OpenBLAS threads only slow the solvers: their dense operations are
# small, and their spinning threads fight PARDISO's (MKL's) for the cores -- the
# paper scene took 14.9 s with both pools on two cores, 8.8 s with OpenBLAS on
# one (MKL keeps its default). Set before numpy is first imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import typer

from compare.scene.config import PRESETS, ConfigError, load_scene, to_toml

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Spring-lattice and FvK-plate d-cones, cross-checked.")

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT = 0, 1, 2
PRESET_HELP = f"one of {sorted(PRESETS)}"
MODEL_HELP = "lattice | fem | ideal"


def _version(value: bool) -> None:
    if value:
        import dcone

        typer.echo(f"dcone {dcone.__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="print the version and exit"),
):
    """Spring-lattice and FvK-plate d-cones, cross-checked."""


def _fail(msg: str) -> None:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)


def _check_out(out: Path, replace: bool | None = None) -> None:
    """Refuse an unwritable or protected ``--out`` before any solve (exit 2)."""
    from compare.scene.output import OutputError, check_output

    try:
        check_output(out, replace)
    except OutputError as exc:
        _fail(str(exc))


def _scene_or_fail(config, preset, set_, model):
    try:
        scene = load_scene(config, preset, set_, model)
    except ConfigError as exc:
        _fail(str(exc))
    from compare.scene.run import LOOSE_GTOL

    if scene.model == "lattice" and scene.solver.gtol > LOOSE_GTOL:
        typer.echo(f"warning: solver.gtol = {scene.solver.gtol!r} is above {LOOSE_GTOL:g}: "
                   "'converged' then means only |F|inf <= gtol, not a minimum to the "
                   "solver's usual accuracy", err=True)
    return scene


def _check_memory(scene) -> None:
    """Refuse a lattice larger than the memory free, with the estimate (exit 2)."""
    from compare.scene.run import check_memory

    why = check_memory(scene)
    if why is not None:
        _fail(why)


def _on_terminal(progress: bool) -> bool:
    # a bar on a log file or a pipe is noise: bars only where a person watches
    return progress and sys.stderr.isatty()


def _fmt(value, spec: str) -> str:
    # a non-finite number is null in result.json; a report line must not crash on it
    return "n/a" if value is None else format(value, spec)


class _Progress:
    """tqdm bar over solver iterations, with energy and max-norm force.

    Shown only when ``enabled`` and stderr is a terminal; :meth:`log` writes a
    line through the bar so that it does not break it.
    """

    def __init__(self, enabled: bool):
        self.bar = None
        self.enabled = _on_terminal(enabled)

    def log(self, msg: str) -> None:
        if self.bar is not None:
            from tqdm import tqdm

            tqdm.write(msg, file=sys.stderr)
        else:
            typer.echo(msg, err=True)

    def __call__(self, info):
        if not self.enabled:
            return None
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(desc="solve", unit="it", file=sys.stderr, dynamic_ncols=True)
        self.bar.update(1)
        self.bar.set_postfix(pass_=info.get("outer", 0), E=f"{info['energy']:.8g}",
                             F=f"{info['gradient_norm']:.2e}", refresh=False)
        return None

    def close(self):
        if self.bar is not None:
            self.bar.close()


@app.command()
def run(
    config: Path | None = typer.Argument(None, help="scene TOML file"),
    preset: str | None = typer.Option(None, "--preset", help=PRESET_HELP),
    model: str | None = typer.Option(None, "--model", help=MODEL_HELP),
    set_: list[str] = typer.Option([], "--set", help="override, key=value (TOML literal)"),
    out: Path = typer.Option(..., "--out", help="run directory to write"),
    overwrite: bool = typer.Option(
        False, "--overwrite", help="replace an existing run directory (only one dcone wrote)"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="progress bar"),
):
    """Solve one scene; write config.toml, result.json and surface.vtu to OUT.

    Exit code 0 when converged, 1 when the solver did not converge (result.json
    is still written, with converged = false, beside surface.partial.vtu and a
    NOT_CONVERGED marker instead of surface.vtu), 2 on bad input (nothing written).
    """
    from compare.scene.output import OutputError, RunDirectoryExists, run_files, write_run
    from compare.scene.run import run_record

    scene = _scene_or_fail(config, preset, set_, model)
    _check_memory(scene)
    _check_out(out, replace=overwrite)
    bar = _Progress(progress)
    try:
        result, surface = run_record(scene, bar)
    finally:
        bar.close()
    try:
        write_run(out, run_files(to_toml(scene.model_dump()), result, surface),
                  overwrite=overwrite)
    except (RunDirectoryExists, OutputError) as exc:
        _fail(str(exc))
    status = "converged" if result["converged"] else "NOT converged"
    parts = [f"{scene.model}: {status} in {result['iterations']} iterations",
             f"{result['wall_seconds']:.1f} s",
             f"|F|inf = {_fmt(result['force_norm_inf'], '.2e')}"]
    if "epsilon" in result:
        parts.append(f"epsilon = {_fmt(result['epsilon'], '.4f')}")
    if "centre_deflection" in result:
        parts.append(f"w(0) = {_fmt(result['centre_deflection'], '.6g')}")
    if "lifted_regions" in result:
        parts.append(f"lifted regions = {result['lifted_regions']}, "
                     f"aperture = {_fmt(result['aperture_deg'], '.1f')} deg")
    typer.echo(", ".join(parts) + f" -> {out}")
    adapt = result.get("adaptivity")
    if adapt:
        typer.echo(("" if adapt["met"] else "warning: ") + adapt["summary"], err=not adapt["met"])
    if not result["converged"]:
        typer.echo(f"not converged: {result['message']} (partial state in "
                   f"{out}/surface.partial.vtu)", err=True)
    raise typer.Exit(EXIT_OK if result["converged"] else EXIT_NOT_CONVERGED)


@app.command()
def paper(
    out: Path = typer.Option(..., "--out", help="directory for runs, figures and reports"),
    quick: bool = typer.Option(False, "--quick", help="small sheet, three thicknesses"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="progress bar"),
):
    """Reproduce Wang & Witten Sec. III: Figs. 1-5, the band-integral table, a report.

    Writes OUT/runs/h*/ (one run directory per thickness, reused when unchanged),
    fig*.png, paper.json, report.md and report.html.
    """
    from compare.studies.paper import reproduce_paper

    _check_out(out)
    bar = _Progress(progress)
    try:
        s = reproduce_paper(out, quick=quick, progress=bar, log=bar.log)
    finally:
        bar.close()
    c = s["main"]["curvature"]
    # the published numbers belong to the paper's scene, not to the quick one
    pub = ("", "", "") if quick else (" (paper -5.5e-05)", " (paper 2.8e-03)", " (paper -0.092)")
    typer.echo(
        f"h = {s['main']['h']}: sector band int K = {c['sector_band']['int_K']:.3g}{pub[0]}, "
        f"int |K| = {c['sector_band']['int_abs_K']:.3g}{pub[1]}; "
        f"slope OP = {s['main']['profile_slope_OP']:.4f}{pub[2]} -> {out}/report.html"
    )
    bad = [r["h"] for r in s["series"] if not r["converged"]]
    if bad:
        typer.echo(f"not converged: h = {bad}", err=True)
        raise typer.Exit(EXIT_NOT_CONVERGED)


@app.command()
def compare(
    config: Path | None = typer.Argument(None, help="scene TOML file"),
    preset: str | None = typer.Option(None, "--preset", help=PRESET_HELP),
    set_: list[str] = typer.Option([], "--set", help="override, key=value (TOML literal)"),
    model: str = typer.Option("fem", "--model",
                              help="the model set against the lattice: fem | ideal"),
    physics: str = typer.Option("matched", "--physics",
                                help="matched: the plate with the lattice's kappa_G where "
                                     "the scene leaves it open; native: each model's own"),
    out: Path = typer.Option(..., "--out", help="directory for both runs and the comparison"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="progress bar"),
):
    """Run one scene on the lattice and on the FEM plate (or the ideal cone) and
    compare every measure.

    Writes OUT/lattice/, OUT/fem/ (or OUT/ideal/; run directories, reused when
    unchanged), compare.json, report.md and figures.
    """
    from compare.studies.comparison import AGAINST, run_comparison, scenes_for

    if model not in AGAINST:
        _fail(f"--model {model!r}: the lattice is compared against one of {', '.join(AGAINST)}")
    if physics not in ("matched", "native"):
        _fail(f"--physics {physics!r}: expected matched or native")
    matched = physics == "matched"
    scene = _scene_or_fail(config, preset, set_, None)
    try:
        lat_scene, _ = scenes_for(scene, model, matched)  # both, before either solve
    except ConfigError as exc:
        _fail(str(exc))
    _check_memory(lat_scene)
    _check_out(out)
    for side in ("lattice", model):
        if (out / side).exists():
            _check_out(out / side, replace=True)
    bar = _Progress(progress)
    try:
        cmp = run_comparison(scene, out, bar, log=bar.log, other=model, matched=matched)
    finally:
        bar.close()
    m = cmp["measures"]
    typer.echo(f"push force: lattice {_fmt(m['push_force']['lattice'], '.5g')}, {model} "
               f"{_fmt(m['push_force'][model], '.5g')}; aperture (profile): lattice "
               f"{_fmt(m['aperture_profile_deg']['lattice'], '.1f')}, {model} "
               f"{_fmt(m['aperture_profile_deg'][model], '.1f')} deg -> {out}/compare.json")
    if not all(cmp["converged"].values()):
        raise typer.Exit(EXIT_NOT_CONVERGED)


@app.command()
def sweep(
    # no square brackets: rich would take "[set]" for markup and drop it
    sweep_file: Path = typer.Argument(
        ..., help="sweep TOML file with base, set and grid tables"),
    out: Path = typer.Option(..., "--out", help="directory of the point run directories"),
    executor: str = typer.Option("local:1", "--executor",
                                 help="local:N | dask-local:N | dask:HOST:PORT"),
    max_points: int = typer.Option(10_000, "--max-points",
                                   help="refuse a grid of more points than this"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="progress bar"),
):
    """Run the cartesian product of scene overrides; skip finished points, retry the rest.

    Writes OUT/<hash>/ per point, OUT/<hash>.failed.json for a failed one, and the
    table OUT/sweep.csv and OUT/sweep.nc. Exit 1 if a point failed or did not
    converge; Ctrl-C stops the workers, keeps every finished point and exits 130
    (SIGTERM: the same, exit 143).
    """
    from compare.scene.sweep import load_sweep, parse_executor, run_sweep

    try:
        if max_points < 1:
            raise ConfigError(f"--max-points {max_points} must be at least 1")
        parse_executor(executor)  # a bad spec is known before the points are built
        sw = load_sweep(sweep_file, max_points=max_points)
    except ConfigError as exc:
        _fail(str(exc))
    _check_out(out)
    res = _on_executor(executor, out, len(sw["points"]) if _on_terminal(progress) else None,
                       lambda ex, tick: run_sweep(sw, out, ex, tick))
    failed = [s for s in res["statuses"] if s["status"] == "failed"]
    unconv = [s for s in res["statuses"] if s["status"] == "not_converged"]
    ran = res["submitted"] - len(failed) - len(unconv)
    typer.echo(f"{len(sw['points'])} points: {res['skipped']} already done, "
               f"{ran} run, {len(failed)} failed, {len(unconv)} not converged "
               f"-> {out}/sweep.csv")
    if failed or unconv:
        raise typer.Exit(EXIT_NOT_CONVERGED)


def _on_executor(spec: str, out: Path, total: int | None, job):
    """Run ``job(executor, progress)`` on the executor ``spec`` with a progress bar
    over ``total`` points; Ctrl-C stops the workers, removes temporaries under
    ``out`` and exits 130 with one line (SIGTERM: the same, exit 143)."""
    import signal

    from compare.scene.sweep import Terminated, make_executor, remove_temporaries, sigterm_stops

    close = None
    bar = None
    with sigterm_stops():
        try:
            try:
                ex, close = make_executor(spec)
            except ConfigError as exc:
                _fail(str(exc))
            if total is not None:
                from tqdm import tqdm

                bar = tqdm(total=total, desc="points", file=sys.stderr)
            res = job(ex, (lambda s: bar.update(1)) if bar else None)
            if bar is not None:
                bar.close()
            close()
        except KeyboardInterrupt as exc:
            # a second Ctrl-C or SIGTERM must not interrupt the clean-up
            previous = {n: signal.signal(n, signal.SIG_IGN)
                        for n in (signal.SIGINT, signal.SIGTERM)}
            try:
                if bar is not None:
                    bar.close()
                if close is not None:
                    close(cancel=True)
                for d in (out, out / "runs"):
                    if d.is_dir():
                        remove_temporaries(d)
            finally:
                for n, handler in previous.items():
                    signal.signal(n, handler)
            term = isinstance(exc, Terminated)
            typer.echo(f"{'terminated' if term else 'interrupted'}: finished points are "
                       "kept; re-run to complete the rest", err=True)
            raise typer.Exit(128 + signal.SIGTERM if term else 130) from None
    return res


@app.command()
def scaling(
    out: Path = typer.Option(..., "--out", help="directory for runs/, scaling.* and report.md"),
    quick: bool = typer.Option(False, "--quick", help="the small scene, three h per model"),
    executor: str = typer.Option("local:1", "--executor",
                                 help="local:N | dask-local:N | dask:ADDRESS"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="progress bar"),
):
    """Both models over the thickness; power-law fits with confidence intervals.

    Lattice on the paper sheet (R_p = 60) and on one twice its size (R_p = 120)
    down to h/R = 3e-4, FEM over h/R = 1e-2 ... 1e-4 at 9 points (mirror,
    adaptive refinement at the plate's defaults; a point whose ladder misses
    fem.tolerance is listed, not fitted). Writes OUT/runs/<hash>/ per point
    (reused on a re-run), OUT/scaling.json, OUT/scaling.csv, OUT/scaling.png
    and OUT/report.md, which says which claim about K_rim/K0 (nearest vertex
    and rim band) the data support on each model and where the models
    disagree. Exit 1 if a point failed or did not converge.
    """
    from compare.studies.scaling import FULL, QUICK, run_scaling, scaling_points

    _check_out(out)
    spec = QUICK if quick else FULL
    n = len(scaling_points(spec))
    s = _on_executor(executor, out, n if _on_terminal(progress) else None,
                     lambda ex, tick: run_scaling(out, ex, quick, tick))
    for name, v in s["verdict"].items():
        for model, text in v.items():
            typer.echo(f"{name}, {'lattice vs fem' if model == 'models' else model}: {text}")
    bad = [r for r in s["rows"] if r["status"] != "done"]
    unmet = [r for r in s["rows"] if r["status"] == "done" and r.get("adaptivity_met") is False]
    typer.echo(f"{len(s['rows'])} points, {len(bad)} not done, {len(unmet)} ladder check not "
               f"met -> {out}/report.md")
    if bad:
        raise typer.Exit(EXIT_NOT_CONVERGED)


@app.command()
def budget(
    config: Path | None = typer.Argument(None, help="scene TOML file"),
    preset: str | None = typer.Option(None, "--preset", help=PRESET_HELP),
    set_: list[str] = typer.Option([], "--set", help="override, key=value (TOML literal)"),
    out: Path = typer.Option(..., "--out", help="directory for runs/, budget.* files"),
    quick: bool = typer.Option(False, "--quick", help="lattice s <= 2, a coarse plate"),
    push_radius: float = typer.Option(2.0, "--push-radius",
                                      help="the matched punch radius rho at s = 1 (a)"),
    executor: str = typer.Option("local:1", "--executor",
                                 help="local:N | dask-local:N | dask:HOST:PORT"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="progress bar"),
):
    """The lattice-plate difference, one modelling choice at a time.

    From the plate at the scene's defaults to the lattice (matched push,
    kappa_G, the lattice at s = 1), then the lattice refined at fixed geometry
    (s = 1 ... 6). Writes OUT/runs/<hash>/ per step (reused on a re-run),
    OUT/budget.json, OUT/budget.md and OUT/budget.png.
    """
    from compare.studies.budget import budget_steps, run_budget

    scene = _scene_or_fail(config, preset or ("small" if config is None else None), set_,
                           None)
    try:
        from compare.scene.config import validate_scene

        if not push_radius > 0:
            raise ConfigError(f"--push-radius {push_radius!r} must be > 0")
        for st in budget_steps(scene, (1, 2) if quick else (1, 2, 3, 4, 5, 6),
                               push_radius=push_radius):
            validate_scene(st.doc)  # every step's scene before any solve
    except ConfigError as exc:
        _fail(f"a budget step's scene is invalid: {exc}")
    _check_out(out)
    n = 6 if quick else 10
    b = _on_executor(executor, out, n if _on_terminal(progress) else None,
                     lambda ex, tick: run_budget(scene, out, ex, quick, tick, push_radius))
    conv = b["lattice_vs_matched_plate"]["measures"]
    for name in ("push_force", "sector_int_abs_K", "aperture_profile_deg"):
        c = conv[name]
        typer.echo(f"{name}: lattice - plate at the finest s: {_fmt(c['finest'], '.3g')}, "
                   f"order {_fmt(c['order'], '.2f')}")
    typer.echo(f"-> {out}/budget.md")
    if not all(st["converged"] for st in b["steps"]):
        raise typer.Exit(EXIT_NOT_CONVERGED)


@app.command()
def apertures(
    out: Path = typer.Option(..., "--out", help="directory for runs/, apertures.* and report.md"),
    quick: bool = typer.Option(False, "--quick",
                               help="three lattice h on the small scene and the ideal"),
    executor: str = typer.Option("local:1", "--executor",
                                 help="local:N | dask-local:N | dask:HOST:PORT"),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="progress bar"),
):
    """The h -> 0 limit: the apertures, psi(0)/eps and I against ln(R/R_c).

    The lattice over h (the paper scene) and over R_p/R at h = 0.102, the plate
    over h/R (mirror half sheet), the ideal cone as the asymptote. Fits each
    measure against 1/ln(R/R_c) with a 95 % interval on its extrapolation and
    says whether each model approaches the ideal's value. Writes
    OUT/runs/<hash>/ per point (reused on a re-run), OUT/apertures.json,
    OUT/apertures.csv, OUT/apertures.png and OUT/report.md. Exit 1 if a point
    failed or did not converge.
    """
    from compare.studies.apertures import FULL, QUICK, apertures_points, run_apertures

    _check_out(out)
    n = len(apertures_points(QUICK if quick else FULL))
    s = _on_executor(executor, out, n if _on_terminal(progress) else None,
                     lambda ex, tick: run_apertures(out, ex, quick, tick))
    for name, vs in s["verdict"].items():
        for m in ("aperture_force_deg", "aperture_profile_deg"):
            typer.echo(f"{name}, {m}: {vs[m]}")
    bad = [r for r in s["rows"] if r["status"] != "done"]
    typer.echo(f"{len(s['rows'])} points, {len(bad)} not done -> {out}/report.md")
    if bad:
        raise typer.Exit(EXIT_NOT_CONVERGED)


@app.command()
def bench(
    out: Path = typer.Option(..., "--out", help="directory for bench.json and the plot"),
    quick: bool = typer.Option(False, "--quick", help="a 12-a sheet instead of the paper's"),
    peers: bool | None = typer.Option(
        None, "--peers/--no-peers",
        help="also run LAMMPS (default: when the bench extra is installed)"),
    plate_peers: bool | None = typer.Option(
        None, "--plate-peers/--no-plate-peers",
        help="also run NGSolve on the supported-edge plates (default: when the ngsolve "
             "extra is installed)"),
):
    """Work-precision: the lattice minimisers and the FEM plates.

    Writes OUT/bench.json (every lattice run, converged or not, with times,
    iterations, evaluations, the lowest Hessian eigenvalues and errors against
    the tightest Newton solve; with LAMMPS also both codes' energies of one
    configuration; with NGSolve the supported-edge plates of both codes under
    plate_peer; why a peer did not run under peers_skipped and
    plate_peers_skipped), OUT/work_precision.png, OUT/plates.json and
    OUT/plates.png (plate error against time per element and mesh, Richardson
    reference and floor, observed orders), OUT/plates_peer.json (the clamped
    FvK disks, dcone's Argyris plates and NGSolve's: seconds to 1e-3 and 1e-4)
    and OUT/report.md.
    """
    from compare.studies.bench import run_bench
    from compare.studies.peer import lammps_available, ngsolve_available

    if peers and not lammps_available():
        _fail("--peers: LAMMPS is not installed (pip install 'dcone[bench]')")
    if plate_peers and not ngsolve_available():
        _fail("--plate-peers: NGSolve is not installed (pip install 'dcone[ngsolve]')")
    _check_out(out)
    _echo_bench(run_bench(out, quick=quick, peers=peers, plate_peers=plate_peers))


def _echo_bench(s: dict) -> None:
    """The bench's summary on the terminal: lattice runs, plates, supported plates."""
    from compare.studies.bench import peer_summary_lines, plate_summary_lines

    if s["peers_skipped"]:
        typer.echo(s["peers_skipped"])
    if s["energy_check"]:
        c = s["energy_check"]
        typer.echo(f"same configuration: dcone {c['dcone']:.15e}, LAMMPS {c['lammps']:.15e} "
                   f"(relative difference {c['relative_difference']:.1e})")
    for r in s["runs"]:
        if "failed" in r:
            typer.echo(f"{r['method']:11s} gtol {r['gtol']:.0e}: failed {r['failed']}")
            continue
        typer.echo(f"{r['method']:11s} gtol {r['gtol']:.0e}: {r['wall_seconds']:8.2f} s "
                   f"{r['iterations'] or 0:7d} it  energy err "
                   f"{r.get('energy_error', float('nan')):.1e}  converged {r['converged']}")
    for line in plate_summary_lines(s["plates"]):
        typer.echo(line)
    if s["plate_peers_skipped"]:
        typer.echo(s["plate_peers_skipped"])
    for line in peer_summary_lines(s["plate_peer"]):
        typer.echo(line)


@app.command()
def presets():
    """List the scene presets."""
    for name, doc in PRESETS.items():
        typer.echo(f"[{name}]")
        typer.echo(to_toml(doc))


@app.command()
def show(
    config: Path | None = typer.Argument(None, help="scene TOML file"),
    preset: str | None = typer.Option(None, "--preset", help=PRESET_HELP),
    model: str | None = typer.Option(None, "--model", help=MODEL_HELP),
    set_: list[str] = typer.Option([], "--set", help="override, key=value (TOML literal)"),
):
    """Print the resolved scene as TOML (validates it; exit 2 if invalid)."""
    scene = _scene_or_fail(config, preset, set_, model)
    typer.echo(to_toml(scene.model_dump()))


def main() -> None:
    """Console-script entry point."""
    from dcone.runtime import keep_freed_memory

    keep_freed_memory()  # no page faults on each Newton step's large arrays
    app()


if __name__ == "__main__":
    main()
