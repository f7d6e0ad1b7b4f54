"""Bad input of every class is refused before any solve: exit 2, one ``error:`` line
naming the key and the value as the user wrote it, no traceback, and nothing
written or deleted (the user guide's "Invalid input").

Each case runs the command in-process (typer's runner), so the table of cases
costs well under a minute; a solve that started would show in the time and in
the files written.
"""

import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from compare.cli import app

runner = CliRunner()


def _tree(root: Path) -> dict:
    """Every path under ``root`` with its size and modification time."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


def _refused(tmp_path, argv, message, exact=False):
    """Run ``argv``; assert exit 2, the message, and an untouched ``tmp_path``."""
    before = _tree(tmp_path)
    res = runner.invoke(app, argv)
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert res.stdout == ""
    line = res.stderr.strip()
    assert line.startswith("error: "), res.stderr
    if exact:
        assert line == f"error: {message}"
    else:  # the message as written, from its start (the rest names the limits)
        assert line.startswith(f"error: {message}"), line
    assert _tree(tmp_path) == before
    return res


# --set on the small lattice scene: (overrides, message)
SET = [
    # ranges and physics
    (["rim.radius=99"], "rim.radius = 99.0 must lie inside the sheet"),
    (["sheet.thickness=1.0"], "sheet.thickness = 1.0 must be below the lattice spacing"),
    (["push.deflection=0.3"], "push.deflection = 0.3 is outside (0, 0.25]"),
    (["push.deflection=-0.1"], "push.deflection = -0.1 is outside (0, 0.25]"),
    (["sheet.size=20.5"], "sheet.size = 20.5: the lattice's hexagon side is a whole"),
    (["sheet.size=2001"], "sheet.size = 2001: Input should be less than or equal to 2000"),
    (["sheet.shape=disk"], "sheet.shape = 'disk': the lattice is a hexagon"),
    (["rim.enabled=false"], "rim.enabled = false: the lattice d-cone always has its rim"),
    (["material.young=2.0"], "material.young / material.poisson are fem keys"),
    (["start.half_width=4.0"], "start.half_width = 4.0 must be 'auto' or in (0, pi)"),
    (["start.half_width=nan"], "start.half_width = nan must be 'auto' or in (0, pi)"),
    (["start.fold_angle=4"], "start.fold_angle = 4: Input should be less than or equal to"),
    (["start.width=0"], "start.width = 0: Input should be greater than 0"),
    (["start.noise=-1e-3"], "start.noise = -0.001: Input should be greater than or equal to 0"),
    (["start.amplitude=-2"], "start.amplitude = -2: Input should be greater than or equal to 0"),
    (["push.xi=0"], "push.xi = 0: Input should be greater than 0"),
    (["push.radius=-1"], "push.radius = -1 must be 'auto' or a number >= 0"),
    (["push.force=-1"], "push.force = -1.0 must be positive"),
    (["push.force=0.01", "push.deflection=0.1"],
     "push: give exactly one of push.deflection or push.force"),
    (["rim.distance=10"], "rim.distance = 10: Input should be less than or equal to 5"),
    (["rim.distance=0"], "rim.distance = 0: Input should be greater than 0"),
    (["rim.strength=nan"], "rim.strength = nan must be 'auto' or a number > 0"),
    (["rim.strength=-1"], "rim.strength = -1 must be 'auto' or a number > 0"),
    (["rim.strength=0"], "rim.strength = 0 must be 'auto' or a number > 0"),
    (["rim.strength=inf"], "rim.strength = inf must be 'auto' or a number > 0"),
    (["solver.maxiter=0"], "solver.maxiter = 0: Input should be greater than or equal to 1"),
    (["solver.gtol=0"], "solver.gtol = 0: Input should be greater than 0"),
    (["solver.gtol=nan"], "solver.gtol = nan: Input should be a finite number"),
    (["solver.gtol=1"], "solver.gtol = 1: Input should be less than 1"),
    (["solver.max_step=0"], "solver.max_step = 0: Input should be greater than 0"),
    (["solver.threads=0"], "solver.threads = 0 must be 'auto' or an int >= 1"),
    (["solver.threads=two"], 'solver.threads = "two" must be \'auto\' or an int >= 1'),
    (["sheet.spacing=-1"], "sheet.spacing = -1: Input should be greater than 0"),
    (["sheet.thickness=-0.1"], "sheet.thickness = -0.1: Input should be greater than 0"),
    (["sheet.thickness=nan"], "sheet.thickness = nan: Input should be a finite number"),
    (["material.spring=0"], "material.spring = 0: Input should be greater than 0"),
    (["seed=-3"], "seed = -3: Input should be greater than or equal to 0"),
    # strict types: what the user wrote is quoted, never a coerced value
    (["sheet.size=big"], 'sheet.size = "big": Input should be a valid number'),
    (['sheet.size="20"'], 'sheet.size = "20": Input should be a valid number'),
    (["sheet.size=true"], "sheet.size = true: Input should be a valid number"),
    (['solver.gtol="1e-6"'], 'solver.gtol = "1e-6": Input should be a valid number'),
    (["rim.enabled=no"], 'rim.enabled = "no": Input should be a valid boolean'),
    (["rim.enabled=1"], "rim.enabled = 1: Input should be a valid boolean"),
    (["seed=1.0"], "seed = 1.0: Input should be a valid integer"),
    (["solver.maxiter=10.5"], "solver.maxiter = 10.5: Input should be a valid integer"),
    (["rim.strength=big"], 'rim.strength = "big": Input should be a valid number'),
    (["rim.radius=[13]"], "rim.radius = [13]: Input should be a valid number"),
    # names
    (["sheet.colour=1"], "unknown key 'sheet.colour'"),
    (["bogus=1"], "unknown key 'bogus'"),
    (["solver.backend=magma"], 'solver.backend = "magma": Input should be \'auto\''),
    (["solver.factor_precision=half"],
     'solver.factor_precision = "half": Input should be \'single\' or \'double\''),
    (["solver.method=simplex"], 'solver.method = "simplex": Input should be'),
    (["noequals"], "--set 'noequals': expected key=value"),
    (["=3"], "--set '=3': empty key"),
    (["sheet.size.x=3"], "sheet.size = {x = 3}: Input should be a valid number"),
]

# --set on the plate (--model fem)
FEM = [
    (["fem.mesh_size=-1"], "fem.mesh_size = -1 must be 'auto' or a size > 0"),
    (["fem.mesh_size=\"x\""], 'fem.mesh_size = "x": Input should be a valid number'),
    (["fem.tolerance=0"], "fem.tolerance = 0: Input should be greater than 0"),
    (["fem.tolerance=1.5"], "fem.tolerance = 1.5: Input should be less than 1"),
    (["fem.max_levels=0"], "fem.max_levels = 0: Input should be greater than or equal to 1"),
    (["fem.refinement=\"yes\""], 'fem.refinement = "yes": Input should be'),
    (["fem.min_size=-0.1"], "fem.min_size = -0.1: Input should be greater than 0"),
    (["fem.mesh_size=15"], "fem.mesh_size = 15.0 is too coarse"),
    (["fem.element=p1"], 'fem.element = "p1": Input should be'),
    (["fem.continuation=[2.0]"],
     "fem.continuation = [2.0] must be mesh sizes decreasing to fem.mesh_size = 5.0"),
    (["fem.continuation=[40.0]"],
     "fem.continuation = [40.0] must be mesh sizes decreasing to fem.mesh_size = 5.0, each at "
     "most half of sheet.size"),
    (["fem.chord_steps=-1"], "fem.chord_steps = -1 must be 'auto' or an int >= 0"),
    (["fem.chord_steps=true"], "fem.chord_steps = true must be 'auto' or an int >= 0"),
    (["fem.chord_steps=-1.0"], "fem.chord_steps = -1.0 must be 'auto' or an int >= 0"),
    (["fem.chord_steps=fifty"], 'fem.chord_steps = "fifty" must be \'auto\' or an int >= 0'),
    (["fem.load_steps=[0.5, 0.2]"], "fem.load_steps = [0.5, 0.2] must be fractions of the push"),
    (["fem.start_half_widths=[4.0]"], "fem.start_half_widths: 4.0 is not in (0, pi)"),
    (["edge.bending=hinged"], 'edge.bending = "hinged": Input should'),
    (["rim.stiffness=-5"], "rim.stiffness = -5 must be 'auto' or a number > 0"),
    (["rim.stiffness=nan"], "rim.stiffness = nan must be 'auto' or a number > 0"),
    (["load.pressure=nan"], "load.pressure = nan: Input should be a finite number"),
    (["material.poisson=0.5"], "material.poisson = 0.5: Input should be less than 0.5"),
    (["material.gaussian_modulus=0.5"],
     "material.gaussian_modulus = 0.5 must lie in (-2 D, 0)"),
    (["material.gaussian_modulus=plate"], 'material.gaussian_modulus = "plate": Input should'),
    (["push.radius=5"], "push.radius = 5.0 must be below a quarter of the rim radius"),
]


@pytest.mark.parametrize(("overrides", "message"), SET)
def test_set_refused(tmp_path, overrides, message):
    argv = ["run", "--preset", "small"]
    for o in overrides:
        argv += ["--set", o]
    _refused(tmp_path, [*argv, "--out", str(tmp_path / "never")], message)


@pytest.mark.parametrize(("overrides", "message"), FEM)
def test_fem_set_refused(tmp_path, overrides, message):
    argv = ["run", "--preset", "small", "--model", "fem"]
    for o in overrides:
        argv += ["--set", o]
    _refused(tmp_path, [*argv, "--out", str(tmp_path / "never")], message)


def test_compare_refuses_a_bad_plate_setting_before_either_solve(tmp_path):
    _refused(tmp_path, ["compare", "--preset", "small", "--set", "fem.mesh_size=15",
                        "--out", str(tmp_path / "cmp")],
             "fem.mesh_size = 15.0 is too coarse for sheet.size = 20.0 (at most half of it)",
             exact=True)


@pytest.mark.parametrize(("argv", "message"), [
    (["--model", "shell"], "model = \"shell\": Input should be 'lattice', 'fem' or 'ideal'"),
    (["--preset", "nope"], "unknown preset 'nope'; known: paper, small"),
])
def test_names_refused(tmp_path, argv, message):
    _refused(tmp_path, ["run", *argv, "--out", str(tmp_path / "never")], message)


# scene files: (file text or None for a directory, message with {path})
FILES = [
    ("[sheet\nsize = 3", "config file {path!r} is not valid TOML"),
    ('[sheet]\nsize = "20"\n', 'sheet.size = "20": Input should be a valid number'),
    ("[sheet]\nsize = true\n", "sheet.size = true: Input should be a valid number"),
    ('[rim]\nenabled = "no"\n', 'rim.enabled = "no": Input should be a valid boolean'),
    ("[solver]\ngtol = nan\n", "solver.gtol = nan: Input should be a finite number"),
    ("[rim]\nstrength = 0.0\n", "rim.strength = 0.0 must be 'auto' or a number > 0"),
    ("[sheet]\ncolour = 1\n", "unknown key 'sheet.colour'"),
    ("sheet = 3\n", "sheet = 3: Input should be a valid dictionary"),
    (b"\xff\xfe[sheet]", "config file {path!r} is not valid TOML"),
    (None, "config file {path!r} is a directory, not a TOML file"),
]


@pytest.mark.parametrize(("text", "message"), FILES)
def test_scene_files_refused(tmp_path, text, message):
    cfg = tmp_path / "scene.toml"
    if text is None:
        cfg.mkdir()
    elif isinstance(text, bytes):
        cfg.write_bytes(text)
    else:
        cfg.write_text(text)
    _refused(tmp_path, ["run", str(cfg), "--out", str(tmp_path / "never")],
             message.format(path=str(cfg)))


def test_missing_scene_file(tmp_path):
    path = str(tmp_path / "nope.toml")
    _refused(tmp_path, ["run", path, "--out", str(tmp_path / "o")],
             f"config file {path!r} not found", exact=True)


# --- output paths: checked before the solve; only what dcone wrote is replaced


def test_overwrite_never_replaces_a_users_directory(tmp_path):
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "chapter1.tex").write_text("years of work")
    _refused(tmp_path, ["run", "--preset", "small", "--out", str(thesis), "--overwrite"],
             f"--out {str(thesis)!r} exists and is not a dcone run directory (no result.json "
             "with provenance): refusing to replace it", exact=True)
    assert (thesis / "chapter1.tex").read_text() == "years of work"


def test_overwrite_never_replaces_a_file(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("mine")
    _refused(tmp_path, ["run", "--preset", "small", "--out", str(f), "--overwrite"],
             f"--out {str(f)!r} is a file, not a directory", exact=True)
    assert f.read_text() == "mine"


def test_overwrite_refuses_the_current_directory(tmp_path, monkeypatch):
    (tmp_path / "result.json").write_text('{"provenance": {}}')
    monkeypatch.chdir(tmp_path)
    _refused(tmp_path, ["run", "--preset", "small", "--out", ".", "--overwrite"],
             "--out '.' is the current directory or holds it: refusing to replace it",
             exact=True)


def test_existing_output_needs_overwrite(tmp_path):
    d = tmp_path / "run"
    d.mkdir()
    _refused(tmp_path, ["run", "--preset", "small", "--out", str(d)],
             f"output directory {str(d)!r} exists (use --overwrite)", exact=True)


def test_output_under_a_file(tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    out = f / "run"
    _refused(tmp_path, ["run", "--preset", "small", "--out", str(out)],
             f"--out {str(out)!r} cannot be written: {str(f)!r} is a file", exact=True)


@pytest.mark.parametrize("command", [
    ["run", "--preset", "small"], ["compare", "--preset", "small"], ["paper", "--quick"],
    ["scaling", "--quick"], ["bench", "--quick", "--no-peers"],
])
def test_unwritable_output_is_refused_before_the_solve(tmp_path, command):
    out = "/proc/dcone-cannot-write/x"
    res = _refused(tmp_path, [*command, "--out", out], f"--out {out!r} cannot be written: ")
    assert "'/proc'" in res.stderr


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes through directory permissions")
def test_read_only_directory(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        _refused(tmp_path, ["run", "--preset", "small", "--out", str(ro / "run")],
                 f"--out {str(ro / 'run')!r} cannot be written: Permission denied")
    finally:
        ro.chmod(0o700)


def test_the_lattice_has_no_penalty_rim(tmp_path):
    _refused(tmp_path, ["run", "--preset", "small", "--set", "rim.model=penalty",
                        "--out", str(tmp_path / "never")],
             "rim.model = 'penalty': the lattice's rim is its C_p / d^8 potential "
             "(the penalty is the plate's)", exact=True)


def test_a_lattice_larger_than_the_memory_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr("compare.scene.run.memory_available", lambda: 2e9)
    _refused(tmp_path, ["run", "--preset", "paper", "--set", "sheet.size=300",
                        "--set", "rim.radius=190.0", "--out", str(tmp_path / "never")],
             "sheet.size = 300: the lattice of 270,901 vertices needs about 4.8 GB "
             "(17 kB a vertex + 0.22 GB, measured), more than the 2.0 GB available",
             exact=True)


def test_the_memory_estimate_follows_the_growth_benchmark():
    from compare.scene.run import lattice_memory_estimate

    # the growth benchmark's peaks (docs/benchmarks.md, "Lattice cost growth":
    # 0.81 GB at R_p = 120, 2.81 GB at 240): the estimate lies above both (it
    # refuses rather than swaps) and within 25 % of them (it does not refuse
    # sheets the machine holds); its per-vertex rate covers the factor's
    # log N growth up to R_p = 600
    for side, peak in ((120, 0.81e9), (240, 2.81e9)):
        assert peak <= lattice_memory_estimate(side) <= 1.25 * peak


def test_a_bad_plate_start_is_refused(tmp_path):
    _refused(tmp_path, ["run", "--preset", "small", "--model", "fem", "--set",
                        "fem.start=penalised", "--out", str(tmp_path / "never")],
             "fem.start = \"penalised\": Input should be 'developable' or 'penalty'",
             exact=True)
