"""Random TOML scenes never crash the validator: exit 0 or 2, never a traceback."""

import string
import tomllib

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from compare.cli import app
from compare.config import to_toml

TABLES = {
    "sheet": ["shape", "size", "thickness", "spacing", "colour"],
    "rim": ["radius", "strength", "distance", "enabled", "stiffness"],
    "push": ["deflection", "force", "xi"],
    "solver": ["method", "gtol", "maxiter", "max_step", "backend"],
    "material": ["spring", "young", "poisson", "gaussian_modulus"],
    "fem": ["mesh_size", "element", "symmetry", "maxiter"],
    "edge": ["bending", "inplane"],
    "load": ["pressure"],
    "start": ["shape", "fold_angle", "half_width", "noise"],
    "bogus": ["x"],
}
values = st.one_of(
    st.integers(-1000, 1000), st.floats(allow_nan=False, allow_infinity=False, width=32),
    st.booleans(), st.text(string.ascii_letters + "-_", max_size=8),
    st.sampled_from(["hexagon", "disk", "auto", "newton", "cg", "mirror", "clamped", "free"]),
    st.lists(st.integers(0, 3), max_size=3),
)
tables = st.dictionaries(
    st.sampled_from(sorted(TABLES)),
    st.dictionaries(st.sampled_from(sorted({k for v in TABLES.values() for k in v})), values,
                    max_size=4),
    max_size=5,
)
top = st.fixed_dictionaries({}, optional={"model": st.sampled_from(["lattice", "fem", "x"]),
                                          "seed": st.integers(-5, 5)})


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(doc=tables, extra=top)
def test_random_scenes_validate_or_exit_2(tmp_path, doc, extra):
    path = tmp_path / "scene.toml"
    text = to_toml({**extra, **doc})
    tomllib.loads(text)  # the generator writes valid TOML
    path.write_text(text)
    res = CliRunner().invoke(app, ["show", str(path)])
    assert res.exit_code in (0, 2), res.output
    assert "Traceback" not in res.output
    if res.exit_code == 2:
        assert res.output.startswith("error: ")


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(raw=st.text(max_size=80))
def test_random_text_is_rejected_cleanly(tmp_path, raw):
    path = tmp_path / "scene.toml"
    path.write_text(raw)
    res = CliRunner().invoke(app, ["show", str(path)])
    assert res.exit_code in (0, 2)
    assert "Traceback" not in res.output
