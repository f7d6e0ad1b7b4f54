"""Smoke test of ``dcone bench --quick``: every run is listed, errors fall with gtol."""

import json

import pytest
from typer.testing import CliRunner

from compare.cli import app


def test_bench_quick(tmp_path):
    res = CliRunner().invoke(app, ["bench", "--quick", "--no-peers", "--no-plate-peers",
                                   "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "bench.json").read_text())
    assert (tmp_path / "work_precision.png").stat().st_size > 1000
    # neither peer, and why: dcone alone on the supported-edge plates' quick ladder
    assert s["peers"] is False and s["peers_skipped"].startswith("LAMMPS skipped")
    assert s["plate_peers"] is False and "--no-plate-peers" in s["plate_peers_skipped"]
    for c in s["plate_peer"]["cases"]:
        assert set(c["runs"]) == {"p3-argyris", "p4-argyris"}
        assert all(len(rs) == 4 and all(r["converged"] for r in rs)
                   for rs in c["runs"].values())
    assert {r["method"] for r in s["runs"]} == {"newton", "newton-double", "lbfgs", "cg"}
    assert len(s["runs"]) == 8  # converged or not, nothing dropped
    assert s["reference"]["force_norm_inf"] <= 1e-10
    for method in ("newton", "newton-double"):  # float32 / float64 factorisations
        newton = [r for r in s["runs"] if r["method"] == method]
        # a tighter force tolerance gives a more accurate energy (measured:
        # single 1.4e-2 -> 2.8e-5, double 3.1e-2 -> 2.7e-4)
        assert newton[1]["energy_error"] < newton[0]["energy_error"]
    for r in s["runs"]:
        assert {"wall_seconds", "iterations", "function_evaluations", "converged"} <= set(r)
    # the plates: every case and element on four meshes, second order in h
    # (measured 1.9-2.1), Richardson within its floor of the independent reference
    plates = json.loads((tmp_path / "plates.json").read_text())["results"]
    assert len(plates) == 12 and all(len(r["runs"]) == 4 for r in plates)
    for r in plates:
        assert all(run["converged"] for run in r["runs"])
        assert all(1.7 < p < 2.3 for p in r["orders_vs_reference"][1:]), r
    assert (tmp_path / "plates.png").stat().st_size > 1000
    assert "## Plates" in (tmp_path / "report.md").read_text()
    for r in s["runs"]:  # every run's minimum is checked, ours included
        assert len(r["hessian_lowest_eigenvalues"]) == 4
        assert r["converged"] <= r["at_minimum"]


@pytest.mark.slow
def test_bench_quick_with_lammps(tmp_path):
    """With the peer: both codes' energies of the reference agree, every LAMMPS run is
    listed, and its tightest hftn run reaches a minimum (measured 3.5 min in all)."""
    from compare.studies.peer import lammps_available

    if not lammps_available():
        pytest.skip("LAMMPS (the bench extra) is not installed")
    res = CliRunner().invoke(app, ["bench", "--quick", "--peers", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "bench.json").read_text())
    assert s["energy_check"]["relative_difference"] < 1e-13  # measured 1.1e-15
    lmp = [r for r in s["runs"] if r["method"].startswith("lammps-")]
    assert {r["method"] for r in lmp} == {"lammps-cg", "lammps-hftn", "lammps-fire"}
    assert len(lmp) == 6
    hftn = [r for r in lmp if r["method"] == "lammps-hftn"]
    # measured: 1.2e-6 force, lowest eigenvalue +2.8e-9, energy error 1.3e-4
    assert hftn[-1]["converged"] and hftn[-1]["energy_error"] < 1e-3


def test_fem_dcone_errors_use_the_richardson_limit_where_there_is_one():
    from compare.studies.bench import fem_dcone_errors

    def run(h, e, f, k):
        bands = {r: dict(int_K=k, int_abs_K=10 * abs(k)) for r in
                 ("sector_band", "core", "rim_region", "edge_region")}
        return dict(mesh_size=h, wall_seconds=10 / h, converged=True, energy=e,
                    push_force=f, bands=bands)

    argyris = dict(element="p3-argyris",
                   runs=[run(4, 1.1, 2.2, -1.0), run(2, 1.02, 2.1, -1.1)],
                   richardson={"energy": dict(richardson=1.0, floor=1e-3)})
    morley = dict(element="p3-morley", runs=[run(4, 0.8, 1.9, -0.9), run(2, 0.9, 2.0, -1.2)])
    e = fem_dcone_errors([argyris, morley])
    # energy: against Argyris's Richardson limit, relative, floor carried
    assert e["energy"]["reference"] == 1.0 and e["energy"]["floor"] == 1e-3
    name, wall, err = e["energy"]["series"][1]
    assert (name, wall) == ("p3-morley", [2.5, 5.0]) and err == pytest.approx([0.2, 0.1])
    # force: no limit, so Argyris's finest; bands in units of its finest int |K|
    assert e["push_force"]["reference"] == 2.1 and e["push_force"]["floor"] is None
    s = e["sector_band.int_K"]
    assert s["scale"] == pytest.approx(11.0)
    assert s["series"][0][2] == pytest.approx([0.1 / 11, 0.0])


def test_time_to_tolerance_needs_every_finer_run_within_it():
    from compare.studies.bench import time_to_tolerance

    runs = [dict(error=e, process_seconds=t) for e, t in
            [(5e-3, 1.0), (8e-4, 2.0), (2e-3, 3.0), (5e-4, 4.0), (1e-4, 5.0)]]
    # 8e-4 at 2 s is a crossing: the next mesh is out again
    assert time_to_tolerance(runs, 1e-3) == 4.0
    assert time_to_tolerance(runs, 1e-4) == 5.0
    assert time_to_tolerance(runs, 1e-5) is None


def test_ngsolve_peer_solves_the_clamped_fvk_disk():
    from compare.studies.peer import ngsolve_available

    if not ngsolve_available():
        pytest.skip("NGSolve not installed (pip install 'dcone[ngsolve]')")
    from compare.studies.bench import PEER_CORE, PLATE_D, PLATE_NU, Y_LARGE
    from compare.studies.peer import ngsolve_disk, ngsolve_plate
    from fem.axisymmetric import centre_deflection

    core, ratio = PEER_CORE
    mesh = ngsolve_disk(1.0, 0.5, core, 0.5 / ratio)
    for kw, ref in [(dict(force=1.0), centre_deflection(1.0, PLATE_D, Y_LARGE, PLATE_NU, F=1.0)),
                    (dict(pressure=2.0),
                     centre_deflection(1.0, PLATE_D, Y_LARGE, PLATE_NU, q=2.0))]:
        r = ngsolve_plate(mesh, young_2d=Y_LARGE, poisson=PLATE_NU, bending=PLATE_D, **kw)
        assert r["converged"] and r["iterations"] < 12
        # an independent code on the same plate (measured 1.2e-4 and 6.3e-5)
        assert abs(r["w0"] / ref - 1) < 1e-3


@pytest.fixture
def plate_peer_only(monkeypatch):
    """``dcone bench --quick`` with the lattice and verification plates stubbed
    out and a tiny supported-plate ladder (two sizes, one element): the
    plate-peer section alone, through the command."""
    import compare.studies.bench as bench

    def lattice(out, quick=False, peers=None):
        return dict(plan=bench.QUICK, reference={}, runs=[], peers=False,
                    peers_skipped=bench.LAMMPS_SKIPPED["off"], energy_check=None,
                    provenance={})

    monkeypatch.setattr(bench, "work_precision", lattice)
    monkeypatch.setattr(bench, "plate_work_precision", lambda sizes: [])
    monkeypatch.setattr(bench, "PEER_SIZES_QUICK", [0.6, 0.5])
    monkeypatch.setattr(bench, "PEER_ELEMENTS", ["p3-argyris"])
    return bench


def _bench_plate_peer(tmp_path, *flags):
    res = CliRunner().invoke(app, ["bench", "--quick", "--no-peers", *flags,
                                   "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    s = json.loads((tmp_path / "bench.json").read_text())
    assert {"plan", "reference", "runs", "peers", "energy_check"} <= set(s)  # the contract
    assert s["plate_peer"] == {k: v for k, v in json.loads(
        (tmp_path / "plates_peer.json").read_text()).items() if k != "provenance"}
    assert s["plate_peer"]["sizes"] == [0.6, 0.5]
    assert [c["case"] for c in s["plate_peer"]["cases"]] == [
        "clamped FvK, pressure q = 2", "clamped FvK, point force F = 1"]
    return s, (tmp_path / "report.md").read_text(), res.output


def test_bench_runs_the_supported_plates_beside_ngsolve(tmp_path, plate_peer_only):
    """With the ngsolve extra: NGSolve's rows beside dcone's in bench.json and
    report.md (measured ~11 s, NGSolve's four solves most of it)."""
    from compare.studies.peer import ngsolve_available

    if not ngsolve_available():
        pytest.skip("NGSolve not installed (pip install 'dcone[ngsolve]')")
    s, report, output = _bench_plate_peer(tmp_path)
    assert s["plate_peers"] is True and s["plate_peers_skipped"] is None
    assert s["plate_peer"]["peer"] == "ngsolve"
    assert s["plate_peer"]["peer_packages"]["ngsolve"]
    for c in s["plate_peer"]["cases"]:
        assert set(c["runs"]) == {"p3-argyris", "ngsolve-hhj3"}
        assert all(len(rs) == 2 and all(r["converged"] for r in rs)
                   for rs in c["runs"].values())
        # both codes on the same plate: w0 within 1e-2 of the independent solution
        assert all(r["error"] < 1e-2 for rs in c["runs"].values() for r in rs)
        assert set(c["ratio_to_ngsolve"]["p3-argyris"]) == {"0.001", "0.0001"}
    assert "## Supported-edge plates against NGSolve" in report
    assert "|  | NGSolve HHJ 3 |" in report and "| dcone p3-argyris |" in report
    assert "skipped" not in report.split("## Supported-edge")[1]
    assert "[ngsolve-hhj3]" in output


def test_bench_says_the_plate_peer_was_skipped(tmp_path, plate_peer_only, monkeypatch):
    """Without NGSolve, dcone alone, and the report says so with the install command;
    --plate-peers then is an input error."""
    import compare.studies.peer as peer

    monkeypatch.setattr(peer, "ngsolve_available", lambda: False)
    res = CliRunner().invoke(app, ["bench", "--quick", "--plate-peers", "--out",
                                   str(tmp_path / "forced")])
    assert res.exit_code == 2
    assert "NGSolve is not installed (pip install 'dcone[ngsolve]')" in res.output
    message = ("NGSolve skipped: the ngsolve extra is not installed "
               "(pip install 'dcone[ngsolve]'); dcone alone on the supported-edge plates.")
    assert plate_peer_only.NGSOLVE_SKIPPED["missing"] == message
    s, report, output = _bench_plate_peer(tmp_path)
    assert s["plate_peers"] is False and s["plate_peers_skipped"] == message
    assert s["plate_peer"]["peer"] is None
    assert all(set(c["runs"]) == {"p3-argyris"} for c in s["plate_peer"]["cases"])
    assert f"**{message}**" in report and message in output
    assert "NGSolve HHJ 3" not in report
    assert f"**{plate_peer_only.LAMMPS_SKIPPED['off']}**" in report
