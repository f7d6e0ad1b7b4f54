"""``dcone budget``: the chain of modelling steps, its dimensionless measures
and the telescoping check, without solves; one quick end-to-end run (slow)."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from compare.cli import app
from compare.scene.config import load_scene, validate_scene
from compare.studies.budget import MEASURES, budget_steps, budget_table, dimensionless, scaled

runner = CliRunner()
NAMES = [n for n, _, _ in MEASURES]


def _values(rng):
    return {n: float(rng.normal()) for n in NAMES}


def test_the_changes_add_up_to_the_total():
    rng = np.random.default_rng(1)
    values = [_values(rng) for _ in range(6)]
    t = budget_table(values)
    for n, kind in ((n, k) for n, _, k in MEASURES):
        parts = [s["changes"][n] for s in t["steps"]]
        assert parts[0] == 0.0
        assert abs(t["residual"][n]) < 1e-14
        scale = 1.0 if kind == "angle" else abs(values[0][n])
        assert t["total"][n] == pytest.approx((values[-1][n] - values[0][n]) / scale)
        # what remains after each step is the total less the changes so far
        assert t["steps"][2]["remaining"][n] == pytest.approx(t["total"][n] - sum(parts[:3]))


def test_a_missing_value_is_none_not_zero():
    rng = np.random.default_rng(2)
    values = [_values(rng) for _ in range(3)]
    values[1]["push_force"] = None
    t = budget_table(values)
    assert t["steps"][1]["changes"]["push_force"] is None
    assert t["residual"]["push_force"] is None


def test_dimensionless_measures():
    r = dict(push_force=2.0, profile_slope_OP=-0.3, epsilon=0.15, aperture_deg=80.0,
             energy=dict(stretch=1.0, bend=4.0, rim=0.5),
             parameters=dict(bending_modulus=0.5, R=13.0))
    d = dimensionless(r)
    assert d["push_force"] == 2.0 * 13.0 / 0.5  # F R / kappa
    assert d["slope_OP"] == pytest.approx(-2.0)  # over epsilon
    assert d["energy_bend"] == 8.0 and d["aperture_deg"] == 80.0
    assert d["sector_int_K"] is None  # absent, not zero


def test_scaling_keeps_the_geometry_and_the_stand_off():
    doc = load_scene(preset="small").model_dump()
    doc["push"]["radius"] = 2.0
    d = scaled(doc, 3)
    assert (d["sheet"]["size"], d["rim"]["radius"], d["push"]["radius"]) == (60, 39.0, 6.0)
    assert d["sheet"]["thickness"] == pytest.approx(0.3)
    assert d["rim"]["distance"] == doc["rim"]["distance"]


def test_the_chain_runs_from_the_plate_to_the_finest_lattice():
    steps = budget_steps(load_scene(preset="small"), (1, 2, 6))
    assert [s.what for s in steps] == ["fem"] * 4 + ["lattice"] * 3
    assert steps[0].doc["push"]["radius"] == "auto"
    assert steps[1].doc["push"]["radius"] == 2.0
    assert steps[2].doc["material"]["gaussian_modulus"] == "lattice"
    assert steps[3].doc["rim"]["model"] == "potential"
    # the rim step starts from the penalty plate of the step before it, so that
    # both sides of it hold the same fold (docs/models.md, "The difference budget")
    assert steps[3].doc["fem"]["start"] == "penalty"
    assert all(s.doc["fem"]["start"] == "developable" for s in steps[:3])
    finest = validate_scene(steps[-1].doc)
    assert finest.sheet.size == 120 and finest.push_radius() == 12.0
    assert finest.sheet.thickness == pytest.approx(0.6)


def test_bad_push_radius_is_refused(tmp_path):
    res = runner.invoke(app, ["budget", "--quick", "--push-radius", "0",
                              "--out", str(tmp_path / "b")])
    assert res.exit_code == 2
    assert res.stderr.strip() == "error: a budget step's scene is invalid: --push-radius 0.0 " \
                                 "must be > 0"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_quick_budget_end_to_end(tmp_path):
    out = tmp_path / "b"
    res = runner.invoke(app, ["budget", "--quick", "--out", str(out), "--no-progress"])
    assert res.exit_code == 0, res.output
    b = json.loads((out / "budget.json").read_text())
    assert [s["name"] for s in b["steps"]][-1] == "lattice resolution s = 2"
    for n in NAMES:
        if b["residual"][n] is not None:
            assert abs(b["residual"][n]) < 1e-12
    assert (out / "budget.md").exists() and (out / "budget.png").exists()
    # the rim step started from the penalty plate (fem.start = "penalty"); a step
    # that changes the number of lifted regions is named in budget.md's flag
    rim = b["steps"][3]
    assert rim["name"].startswith("rim:")
    assert b["same_state"] == (not b["state_changes"])
    for c in b["state_changes"]:
        assert c["penalty_start"] == (c["step"] == rim["name"])
        assert f"- {c['step']}: " in (out / "budget.md").read_text()
